"""The Hydra configs, shipped inside the wheel as ``ergn_rl.conf`` (see pyproject.toml)."""
