"""Task layer: the only code that knows about Hydra. Each task exposes ``run(cfg)``."""
