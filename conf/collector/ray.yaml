# Env steps in `workers` Ray actors (TorchRL's RayCollector, sync=True: on-policy), each with
# env.num_envs / workers sims, cpus_per_worker physics threads and num_cpus; the update stays in
# the trainer's process. Needs the extra: pip install -e '.[ray]' (README: starting a cluster).
#   python train.py collector=ray collector.ray.address=auto collector.workers=32 env.num_envs=64
backend: ray
workers: 2
# collector.ray.address: null (the default) starts a local Ray in this process, "auto" or
# "host:port" joins a cluster; collector.ray.num_cpus: that local Ray's CPUs (null: all of them)
