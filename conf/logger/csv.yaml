# Metrics as CSV files under the Hydra run dir (<run dir>/logs/): the schema's settings
# (exoplore/config.py LoggerConfig: backend csv, every iteration).
