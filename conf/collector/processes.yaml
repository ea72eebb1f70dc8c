# Env steps in `workers` processes on this machine (TorchRL's MultiSyncCollector), each with
# env.num_envs / workers sims and cpus_per_worker physics threads; the update stays in the
# trainer's process. Core rule: workers x cpus_per_worker <= cores.
#   python train.py collector=processes collector.workers=4 collector.cpus_per_worker=4
backend: processes
workers: 2
