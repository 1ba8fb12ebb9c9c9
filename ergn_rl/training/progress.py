"""Where metrics go: ``metrics.csv`` (always), a TorchRL logger (csv / wandb / tensorboard /
none), and a progress bar on a terminal or plain log lines otherwise."""

from __future__ import annotations

import csv
import logging
import os
import sys
from pathlib import Path

from omegaconf import DictConfig

log = logging.getLogger("ergn_rl")

# metrics.csv columns, in order (a row per collector batch)
COLUMNS = ("iteration", "frames", "episodes", "updates", "epsilon", "loss", "q_mean",
           "episode_return", "return_paper_scale", "coverage", "repaired", "faults",
           "fps", "collect_s", "update_s", "elapsed_s", "lr", "loss_margin", "rss_mb")
#: columns that measure the machine, not the run (they differ between two runs of one seed)
TIMING_COLUMNS = ("fps", "collect_s", "update_s", "elapsed_s", "rss_mb")


class MetricsCSV:
    """Append-only ``metrics.csv`` with ``columns`` (:data:`COLUMNS` plus an algorithm's own);
    reopening (resume) keeps earlier rows and the file's own columns (a run started by an older
    version goes on without the newer columns)."""

    def __init__(self, path: Path, columns: tuple[str, ...] = COLUMNS) -> None:
        self.path = Path(path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self.columns = tuple(columns)
        if not new:
            with open(self.path, newline="") as fh:
                self.columns = tuple(next(csv.reader(fh)))
        self.fh = open(self.path, "a", newline="")
        self.writer = csv.DictWriter(self.fh, fieldnames=self.columns, extrasaction="ignore")
        if new:
            self.writer.writeheader()

    def write(self, row: dict) -> None:
        self.writer.writerow({k: row.get(k, "") for k in self.columns})
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


def drop_rows_after(run_dir: Path, iteration: int, frames: int) -> int:
    """Before a resume from ``iteration`` (``frames``): remove the rows that a killed run
    logged after its checkpoint, from ``metrics.csv`` (by iteration) and from the CSV logger's
    ``logs/**/scalars/*.csv`` (by step), so that no iteration appears twice. Each file is
    rewritten atomically; returns the number of ``metrics.csv`` rows dropped."""
    dropped = 0
    path = Path(run_dir) / "metrics.csv"
    if path.exists() and path.stat().st_size:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        col = rows[0].index("iteration")
        kept = [rows[0]] + [r for r in rows[1:] if r and int(r[col]) <= iteration]
        dropped = len(rows) - len(kept)
        _rewrite(path, lambda fh: csv.writer(fh).writerows(kept))
    for scalars in (Path(run_dir) / "logs").glob("**/scalars/*.csv"):
        lines = scalars.read_text().splitlines(keepends=True)
        kept_lines = [ln for ln in lines if ln.strip() and int(float(ln.split(",")[0])) <= frames]
        if len(kept_lines) != len(lines):
            _rewrite(scalars, lambda fh, k=kept_lines: fh.writelines(k))
    if dropped:
        log.info("resume: dropped %d metrics.csv rows logged after the checkpoint", dropped)
    return dropped


def _rewrite(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        write(fh)
    os.replace(tmp, path)


def rss_mb() -> float:
    """This process's resident memory in MB (Linux ``/proc``; NaN elsewhere)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
    except (OSError, ValueError, IndexError):
        return float("nan")


def make_logger(cfg: DictConfig, run_dir: Path, exp_name: str):
    """A TorchRL logger for ``cfg.logger.backend``, or ``None`` for ``none``."""
    backend = cfg.logger.backend
    if backend == "none":
        return None
    from torchrl.record.loggers import CSVLogger, TensorboardLogger, WandbLogger

    log_dir = run_dir / "logs"
    if backend == "csv":
        return CSVLogger(exp_name=exp_name, log_dir=str(log_dir))
    if backend == "tensorboard":
        return TensorboardLogger(exp_name=exp_name, log_dir=str(log_dir))
    mode = cfg.logger.get("mode", "offline")
    os.environ.setdefault("WANDB_MODE", mode)
    os.environ.setdefault("WANDB_SILENT", "true")
    return WandbLogger(exp_name=exp_name, offline=(mode != "online"), save_dir=str(log_dir),
                       project=cfg.logger.project, config=_plain(cfg), mode=mode)


def _plain(cfg: DictConfig) -> dict:
    from omegaconf import OmegaConf

    return OmegaConf.to_container(cfg, resolve=True)


class Progress:
    """A tqdm bar over frames when attached to a terminal, plain log lines otherwise."""

    SHOWN = ("episodes", "coverage", "repaired", "episode_return", "epsilon", "fps")

    def __init__(self, mode: str, total_frames: int, start_frames: int = 0) -> None:
        if mode == "auto":
            mode = "bar" if sys.stderr.isatty() else "lines"
        self.mode = mode
        self.bar = None
        if mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=total_frames, initial=start_frames, unit="frame",
                            dynamic_ncols=True)

    def update(self, frames_done: int, row: dict) -> None:
        shown = {k: row[k] for k in self.SHOWN if row.get(k) not in (None, "")}
        if self.bar is not None:
            self.bar.update(frames_done)
            self.bar.set_postfix({k: _fmt(v) for k, v in shown.items()}, refresh=False)
        elif self.mode == "lines":
            text = " ".join(f"{k}={_fmt(v)}" for k, v in shown.items())
            log.info("frames=%d %s", row["frames"], text)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _fmt(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)
