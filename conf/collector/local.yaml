# Env steps in the trainer's own process (TorchRL's Collector): the default, what every run did
# before this group existed; the schema's settings (exoplore/config.py CollectorConfig).
# exoplore/learn/collectors.py
