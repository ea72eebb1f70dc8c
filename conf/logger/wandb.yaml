# Weights & Biases, offline by default (no network here): `wandb sync <run dir>/wandb/offline-run-*`.
# Project, mode, entity, tags: logger.wandb.* (exoplore/config.py WandbConfig).
backend: wandb
