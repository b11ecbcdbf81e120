"""torchhmc's Hydra configuration, shipped inside the wheel as ``torchhmc.conf``."""
