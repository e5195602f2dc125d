"""Where a config's values come from, in one place.

    defaults (the dataclass fields of agents/config.py; each field's doc says what it is and,
              where a default was measured, why it is what it is)
      <- the config file (or a dict config), or else the tuned preset for the env id if one ships
      <- overrides (--set KEY=VALUE)

`resolve` returns the config and, per key, where its value came from (what
``drivesim train --show-config`` prints after each value). Every preset pins every key it
relies on, so a change of the defaults never changes what a preset does
(tests/test_preset_fingerprints.py checks it bit for bit).

The defaults are one set for discrete and continuous control alike: measured on the
standard Gymnasium envs of bench/bench_defaults.py (bench/RESULTS.md, "Defaults"), no
default had to depend on the action space or on what else the env declares. The exploration
keys (`exploration`, `log_std_init`, `sde_sample_freq`) only act on continuous actions: a
discrete policy has no noise to shape, so one set serves both (the hybrid's gSDE default and
a Discrete env's runs, which it leaves bit for bit the same).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from .config import CommonConfig, config_class, load_toml, make_config, preset_path


def resolve(algo: str, env_id: str, config_file: str | Path | None = None, overrides: dict[str, Any] | None = None, *,
            values: dict[str, Any] | None = None, use_preset: bool = True) -> tuple[CommonConfig, str, dict[str, str]]:
    """The config of `algo` on `env_id`: (config, a short description of its source, key -> origin).

    `values` (a dict config) takes the place of a config file; `use_preset=False` ignores any
    shipped preset (the defaults, as an env without a preset gets them)."""
    cls = config_class(algo)
    origins = {f.name: "default" for f in dataclasses.fields(cls)}
    chosen: dict[str, Any] = {}
    source = "defaults"
    if values is not None:
        chosen, source = dict(values), "config dict"
    elif config_file is not None:
        chosen, source = load_toml(config_file), str(config_file)
    elif use_preset and (p := preset_path(algo, env_id)) is not None:
        chosen, source = load_toml(p), f"preset {p.name}"
    cfg = make_config(algo, chosen)
    origins.update({key: source for key in chosen})
    if overrides:
        cfg = make_config(algo, overrides, base=cfg)
        source += " + overrides"
        origins.update({key: "override" for key in overrides})
    return cfg, source, origins
