"""What a run writes to its directory while it trains: `episodes.csv` (one row per
finished episode), `metrics.csv` (training scalars, every `log_interval` steps), `tb/`
(TensorBoard) and `config.toml` (the resolved config, itself usable as `--config`)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from .checkpoint import atomic_write_bytes
from .config import CommonConfig, to_dict

METRIC_KEYS = ("step", "episodes", "time", "sps", "policy_loss", "value_loss", "entropy", "approx_kl", "clipfrac",
               "explained_variance", "multiplier_std", "lr", "clip_eps", "q", "action_std", "recent_return")
CHART_KEYS = ("sps", "recent_return", "lr", "clip_eps", "time")  # TensorBoard group "charts"; the rest go to "losses"


class RunLog:
    """The CSV and TensorBoard writers of a run directory (nothing is written without one).
    A resumed run appends to the CSVs it finds."""

    def __init__(self, out_dir: Path | None, tensorboard: bool, append: bool):
        self.out_dir = out_dir
        self.tb = None
        self._ep_fh = self._m_fh = None
        if out_dir is None:
            return
        out_dir.mkdir(parents=True, exist_ok=True)
        mode = "a" if append else "w"
        new_ep = not (append and (out_dir / "episodes.csv").exists())
        new_m = not (append and (out_dir / "metrics.csv").exists())
        self._ep_fh = open(out_dir / "episodes.csv", mode, newline="")
        self._m_fh = open(out_dir / "metrics.csv", mode, newline="")
        self.ep = csv.writer(self._ep_fh)
        self.m = csv.DictWriter(self._m_fh, fieldnames=METRIC_KEYS, extrasaction="ignore")
        if new_ep:
            self.ep.writerow(["episode", "step", "return", "length", "time"])
        if new_m:
            self.m.writeheader()
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.tb = SummaryWriter(str(out_dir / "tb"))

    def episode(self, index: int, step: int, ret: float, length: int, t: float) -> None:
        if self._ep_fh is not None:
            self.ep.writerow([index, step, f"{ret:.4f}", length, f"{t:.2f}"])
        if self.tb is not None:
            self.tb.add_scalar("charts/episode_return", ret, step)
            self.tb.add_scalar("charts/episode_length", length, step)

    def metrics(self, row: dict[str, float]) -> None:
        if self._m_fh is not None:
            self.m.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
            self._m_fh.flush()
            self._ep_fh.flush()
        if self.tb is not None:
            for k, v in row.items():
                if k not in ("step", "episodes") and isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v)):
                    group = "charts" if k in CHART_KEYS else "losses"
                    self.tb.add_scalar(f"{group}/{k}", v, row["step"])

    def close(self) -> None:
        for fh in (self._ep_fh, self._m_fh):
            if fh is not None:
                fh.close()
        if self.tb is not None:
            self.tb.close()


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


def write_config_toml(path: Path, algo: str, env_id: str, env_kwargs: dict, seed: int, cfg: CommonConfig) -> None:
    lines = [f"# drivesim train --algo {algo} --env {env_id} --seed {seed}", f"# env_kwargs = {env_kwargs!r}", "# usable as --config"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in to_dict(cfg).items()]
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())  # a crash leaves the old one or the new one
