"""Integration tier: the real MuJoCo model and env, the apps as subprocesses, launchers, shipped models."""
