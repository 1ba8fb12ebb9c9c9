"""The configuration layer: where the Hydra configs live, the one table of field rules, and the
one-line errors of the entry points.

| file        | what it holds                                                            |
|-------------|--------------------------------------------------------------------------|
| schema.py   | ``FIELDS``: every field's type and range; ``validate_config``; the       |
|             | evaluation's and the search's own fields (``EVAL_FIELDS``, ``SEARCH_FIELDS``) |
| compose.py  | ``conf_dir`` (checkout or wheel), ``compose_config``, CLI overrides      |
| cli.py      | user errors as one line on stderr, unknown group options                  |
"""

from ergn_rl.config.compose import apply_cli_overrides, compose_config, conf_dir
from ergn_rl.config.schema import (
    ConfigError,
    resolve_device,
    validate_config,
    validate_training_config,
)

__all__ = ["ConfigError", "apply_cli_overrides", "compose_config", "conf_dir", "resolve_device",
           "validate_config", "validate_training_config"]
