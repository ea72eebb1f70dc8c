"""Unit tier: stub envs and hand-computed values; no MuJoCo model is built, no app is run."""
