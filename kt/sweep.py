"""Sweep-level progress for ``kt-run -m``: a Hydra callback that logs lines like

    sweep: 12/40 jobs done (4 skipped), 35 s elapsed, ~82 s left

It is registered in ``conf/config.yaml`` under ``hydra.callbacks.sweep_progress`` and works the
same under every launcher. Where Hydra 1.3 calls each hook:

- ``on_multirun_start`` / ``on_multirun_end``: once, in the process you started (the "main"
  process), before the sweeper expands the sweep and after every job has returned.
- ``on_job_start`` / ``on_job_end``: in the process that runs the job. With the basic launcher
  that is the main process; with joblib it is a loky worker; with submitit (local or SLURM) it
  is a separate Python process whose output goes to ``<sweep dir>/.submitit/<job id>/``; with
  ray it is a ray worker. The callback object reaches the workers pickled inside Hydra's context,
  so what ``on_multirun_start`` stored (the ledger path, the main process id) travels with it.

So each job's ``on_job_end`` leaves a marker in a ledger folder of the sweep directory: an empty
file named ``<job num>.<ran|skipped|failed>`` (creating a file is atomic also on the NFS of a
cluster, where appends from several hosts are not), and only the main process logs: directly
from ``on_job_end`` when the job ran there, and from a small polling thread while jobs run
elsewhere. The total is the number of jobs the basic
sweeper will launch, computed in ``on_multirun_start`` from ``hydra.sweeper.params`` and the
command-line overrides exactly as the sweeper expands them; under another sweeper (or a sweep
the expansion cannot be repeated for) the lines give the done count and the elapsed time only.
The time left extrapolates the sweep's rate of work since the first job that ran in this
invocation finished (skipped jobs are instant; start-up time is left out).
"""

from __future__ import annotations

import atexit
import logging
import os
import shutil
import socket
import threading
import time
from pathlib import Path
from typing import Any, Optional

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger("kt.sweep")

LEDGER_PREFIX = ".kt-progress-"
BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"
JOB_SKIPPED = "skipped"  # what kt-run's task function returns for a job already complete


def count_sweep_jobs(config: DictConfig) -> Optional[int]:
    """The number of jobs the basic sweeper launches for this multirun config (None if unknown)."""
    sweeper = config.hydra.sweeper
    if OmegaConf.select(sweeper, "_target_") != BASIC_SWEEPER:
        return None
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    params = OmegaConf.select(sweeper, "params") or {}
    lines = [f"{key}={value}" for key, value in params.items()]
    lines += list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
    overrides = OverridesParser.create().parse_overrides(lines)
    batches = BasicSweeper.split_arguments(overrides, OmegaConf.select(sweeper, "max_batch_size"))
    return sum(len(batch) for batch in batches)


def _job_dirs(config: DictConfig) -> Optional[str]:
    """Where the jobs of a sweep over several presets go (``outputs/sweeps/fig3a, .../fig3b``,
    as the default ``hydra.sweep.dir`` names each job's preset), or None for one folder."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    raw = str(OmegaConf.to_container(config.hydra.sweep, resolve=False).get("dir", ""))
    if "${experiment}" not in raw:
        return None
    lines = list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
    for override in OverridesParser.create().parse_overrides(lines):
        if override.key_or_group == "experiment" and override.is_choice_sweep():
            presets = [str(value) for value in override.sweep_iterator()]
            where = ", ".join(str(Path(raw.replace("${experiment}", p)).absolute()) for p in presets)
            return f"{where} (this sweep's own record: {Path(str(config.hydra.sweep.dir)).absolute()})"
    return None


def _remove_stale_ledgers(sweep_dir: Path) -> None:
    """Delete the ledgers that killed sweeps of this host left behind (their process is gone)."""
    prefix = f"{LEDGER_PREFIX}{socket.gethostname()}-"
    for path in sweep_dir.glob(f"{prefix}*"):
        try:
            os.kill(int(path.name[len(prefix):]), 0)
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
        except (ValueError, OSError):
            pass


def _seconds(value: float) -> str:
    value = int(round(value))
    if value < 120:
        return f"{value} s"
    minutes, seconds = divmod(value, 60)
    if minutes < 120:
        return f"{minutes} min {seconds:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def progress_line(done: int, total: Optional[int], ran: int, skipped: int, failed: int,
                  elapsed: float, seconds_per_job: Optional[float] = None) -> str:
    """``sweep: 12/40 jobs done (4 skipped), 35 s elapsed, ~82 s left``.

    The time left is ``seconds_per_job`` (of the sweep's wall clock: parallel jobs count once)
    times the jobs left; without it, the line gives no estimate.
    """
    count = f"{done}/{total}" if total is not None else f"{done}"
    notes = [f"{n} {what}" for n, what in ((skipped, "skipped"), (failed, "failed")) if n]
    text = f"sweep: {count} jobs done" + (f" ({', '.join(notes)})" if notes else "")
    text += f", {_seconds(elapsed)} elapsed"
    if total is not None and done < total and seconds_per_job is not None:
        text += f", ~{_seconds((total - done) * seconds_per_job)} left"
    return text


class SweepProgress(Callback):
    """Logs one progress line per finished job of a multirun (see the module's docstring)."""

    def __init__(self, poll_seconds: float = 1.0) -> None:
        self.poll_seconds = float(poll_seconds)
        self._ledger: Optional[str] = None
        self._main_pid: Optional[int] = None
        self._total: Optional[int] = None
        self._started = 0.0
        self._reported = 0
        self._first_work: Optional[tuple[float, int]] = None  # (when, jobs worked) first seen
        self._lock: Optional[threading.Lock] = None
        self._stop: Optional[threading.Event] = None
        self._thread: Optional[threading.Thread] = None
        self._relay_failures = False  # say failed jobs' lines from the ledger (submitit)
        self._relayed: set = set()  # the failure markers already said

    # Workers receive a pickled copy: locks and threads stay behind.
    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.update(_lock=None, _stop=None, _thread=None)
        return state

    # ---- main process -------------------------------------------------------------------------
    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir)).absolute()
        sweep_dir.mkdir(parents=True, exist_ok=True)
        self._main_pid = os.getpid()
        _remove_stale_ledgers(sweep_dir)
        ledger = sweep_dir / f"{LEDGER_PREFIX}{socket.gethostname()}-{self._main_pid}"
        shutil.rmtree(ledger, ignore_errors=True)
        ledger.mkdir()
        self._ledger = str(ledger)
        # Hydra skips on_multirun_end when a job failed (it raises the job's error first): the
        # main process relays what is left and removes its ledger on its way out then.
        atexit.register(self._at_exit, str(ledger))
        try:
            self._total = count_sweep_jobs(config)
        except Exception as error:  # an expansion we cannot repeat: report counts only
            log.debug("sweep: cannot count the jobs (%s)", error)
            self._total = None
        self._started = time.monotonic()
        self._reported = 0
        # submitit's jobs print into .submitit/<job id>/, not here: their failures are said here.
        target = str(OmegaConf.select(config, "hydra.launcher._target_", default=""))
        self._relay_failures = "submitit" in target
        self._relayed = set()
        self._first_work = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, name="kt-sweep-progress", daemon=True)
        self._thread.start()
        if self._total is not None:
            log.info("sweep: %d jobs in %s", self._total, _job_dirs(config) or sweep_dir)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        if self._stop is not None:
            self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        if self._ledger is None:
            return
        ran, skipped, failed = self._counts()
        done = ran + skipped + failed
        if done != self._reported:
            log.info(self._line(ran, skipped, failed))
        shutil.rmtree(self._ledger, ignore_errors=True)
        self._ledger = None

    def _at_exit(self, ledger: str) -> None:
        if self._ledger == ledger and self._relay_failures and self._lock is not None:
            with self._lock:  # the polling thread may still be relaying
                self._relay()
        shutil.rmtree(ledger, ignore_errors=True)

    def _poll(self) -> None:
        assert self._stop is not None
        while not self._stop.wait(self.poll_seconds):
            self._report()

    def _counts(self) -> tuple[int, int, int]:
        try:
            words = [name.rpartition(".")[2] for name in os.listdir(self._ledger)]
        except OSError:
            words = []
        return words.count("ran"), words.count("skipped"), words.count("failed")

    def _line(self, ran: int, skipped: int, failed: int) -> str:
        # Rate of work from the first job seen finished on, so that the start-up (Python imports,
        # a worker pool, a queue) does not inflate the estimate; failed jobs took time too. No
        # estimate until a job has finished after that first one.
        now, worked = time.monotonic(), ran + failed
        per_job = None
        if worked and self._first_work is None:
            self._first_work = (now, worked)
        if self._first_work is not None and worked > self._first_work[1]:
            per_job = (now - self._first_work[0]) / (worked - self._first_work[1])
        return progress_line(ran + skipped + failed, self._total, ran, skipped, failed,
                             now - self._started, per_job)

    def _report(self) -> None:
        if self._lock is None:
            return
        with self._lock:
            ran, skipped, failed = self._counts()
            done = ran + skipped + failed
            if self._relay_failures:
                self._relay()
            if done > self._reported:
                self._reported = done
                log.info(self._line(ran, skipped, failed))

    def _relay(self) -> None:
        """Log the failure line each failed job left in its marker, once (submitit launchers)."""
        try:
            names = [n for n in os.listdir(self._ledger) if n.endswith(".failed") and n not in self._relayed]
        except OSError:
            return
        for name in sorted(names):
            self._relayed.add(name)
            try:
                text = Path(self._ledger, name).read_text().strip()
            except OSError:
                continue
            if text:
                log.error("%s", text)

    # ---- the process that runs the job --------------------------------------------------------
    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        if self._ledger is None:
            return
        from hydra.core.utils import JobStatus

        num = OmegaConf.select(config, "hydra.job.num", default=None)
        said = ""  # a failed job's line
        if job_return.status != JobStatus.COMPLETED:
            status = "failed"
            # Hydra prints the error of the first failed job only, at the end of the sweep: each
            # failed job says why here, in its log and on the console.
            try:
                job_return.return_value
            except Exception as error:  # the property re-raises the job's exception
                overrides = " ".join(OmegaConf.select(config, "hydra.overrides.task", default=[]) or [])
                text = str(error) if getattr(error, "__module__", "").startswith("kt.") \
                    else f"{type(error).__name__}: {error}"
                said = f"sweep: job {num} ({overrides}) failed: {text}"
                log.error("%s", said)
        else:
            status = "skipped" if job_return.return_value == JOB_SKIPPED else "ran"
        name = f"{num if num is not None else f'{os.getpid()}-{time.time_ns()}'}.{status}"
        try:
            if status == "failed":  # with its line, for the main process to relay (submitit)
                draft = Path(self._ledger, f"{name}.{os.getpid()}.draft")
                draft.write_text(said + "\n")
                os.replace(draft, Path(self._ledger, name))
            else:
                Path(self._ledger, name).touch()
        except OSError as error:  # progress only: never fail a job over it
            log.debug("sweep: cannot mark job %s done (%s)", num, error)
        if os.getpid() == self._main_pid:
            self._report()
