"""Command-line entry points: ``kt-run`` (Hydra) and ``kt-plot``.

``kt-run`` only turns the composed config into typed settings, decides whether the job directory
may be written, calls ``kt.experiment.run`` and hands the rows to ``kt.results``.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from kt.config import ConfigError, register_schemas, settings_from_config
from kt.results import RESULTS_NAME, completed_config_hash, write_results

log = logging.getLogger("kt")
register_schemas()


class OutputExists(RuntimeError):
    """The job directory holds results of a different configuration."""


def _fail(message: str, code: int = 2):
    if os.environ.get("HYDRA_FULL_ERROR") == "1":
        raise ConfigError(message)
    print(f"kt-run: error: {message}", file=sys.stderr)
    raise SystemExit(code)


def _progress_bar(total_seconds: float):
    """A tqdm bar over exploration seconds when stderr is a terminal; None otherwise."""
    if not sys.stderr.isatty() or os.environ.get("KT_NO_PROGRESS"):
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=total_seconds, unit="s", leave=False, desc="exploring")

    def update(when, _elapsed):
        bar.update(when - bar.n)

    return bar, update


def run_job(cfg: DictConfig, output_dir: Path) -> Path | None:
    """Validate, run and write one job; return the results path (None if it was already done)."""
    from kt.experiment import run

    try:
        settings = settings_from_config(cfg)
    except ConfigError as error:
        _fail(str(error))
    config_hash = settings.config_hash()
    results = output_dir / RESULTS_NAME
    if results.exists():
        if completed_config_hash(output_dir) == config_hash:
            log.info("already complete, skipped: %s", results)
            return None
        _fail(f"{results} already holds results of a different configuration; refusing to "
              "overwrite them (choose another hydra.run.dir / hydra.sweep.dir, or move them)")
    bar, update = _progress_bar(settings.schedule.duration)
    started = time.perf_counter()
    try:
        rows = run(settings, progress=update)
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - started
    write_results(output_dir, rows, config_hash,
                  meta={"label": settings.run_label, "seed": settings.seed, "wall_seconds": round(seconds, 3)})
    last = rows[-1]
    log.info("%s seed %d: reaching rate %.3f at %g s (%.1f s wall) -> %s", settings.run_label,
             settings.seed, last["reaching_rate"], last["time"], seconds, results)
    return results


@hydra.main(version_base="1.3", config_path="pkg://kt.conf", config_name="config")
def _hydra_entry(cfg: DictConfig) -> None:
    output_dir = Path(HydraConfig.get().runtime.output_dir)
    path = run_job(cfg, output_dir)
    if HydraConfig.get().mode.name == "RUN":
        print(f"results: {path or output_dir / RESULTS_NAME}")


def run_main() -> None:
    """``kt-run``."""
    _hydra_entry()


def plot_main() -> None:
    """``kt-plot``."""
    from kt.plot import main

    raise SystemExit(main())
