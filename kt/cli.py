"""Command-line entry points: ``kt-run`` (Hydra) and ``kt-plot``.

``kt-run`` only turns the composed config into typed settings, decides whether the job directory
may be written, calls ``kt.experiment.run`` and hands the rows to ``kt.results``.
"""

from __future__ import annotations

import contextlib
import functools
import json
import locale
import logging
import math
import os
import re
import shlex
import shutil
import signal
import sys
import threading
import time
import warnings
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.errors import CompactHydraException
from omegaconf import DictConfig

from kt import __version__
from kt.config import ConfigError, register_schemas, settings_from_config
from kt.numba_cache import sources_digest
from kt.results import (RESULTS_NAME, atomic_write_text, completed_config_hash, read_record, results_text,
                        same_cells, write_results, write_results_text)
from kt.sweep import JOB_SKIPPED
from kt.threads import threads_problem, usable_cores as _usable_cores

log = logging.getLogger("kt")
register_schemas()


def _skip_sweep_precheck() -> None:
    """Let every sweep job validate its own overrides instead of composing all of them up front.

    Hydra's BasicSweeper composes each job's config once in the launching process only to check
    its overrides, and the launcher composes it again to run the job (in the workers, under
    joblib). Composition costs about 0.35 s per job here: for the 310 jobs of ``make reproduce``
    that serial check took longer than the experiments. An illegal override still fails its job
    with Hydra's own message, and the sweep exits non-zero.
    """
    from hydra.plugins.sweeper import Sweeper  # the base class: plugin discovery re-imports BasicSweeper

    Sweeper.validate_batch_is_legal = lambda self, batch: None


_skip_sweep_precheck()
# conf/hydra/launcher/*.yaml shadow the launcher plugins' configs of the same names on purpose
# (they repeat every key, see conf/hydra/launcher/joblib.yaml); Hydra 1.3 warns about that.
warnings.filterwarnings("ignore", message=r"\s*'hydra/launcher/\w+' is validated against ConfigStore schema")


class OutputExists(RuntimeError):
    """The job directory holds results of a different configuration."""


# The errors a sweep job raises: Hydra prints a CompactHydraException as its message alone.
# Classes of the module, not made on the fly: joblib pickles a worker's error by its name.
class SweepConfigError(ConfigError, CompactHydraException):
    """A bad value, in a sweep job."""


class SweepOutputExists(OutputExists, CompactHydraException):
    """A job directory holding other results, in a sweep job."""


_IN_SWEEP = {ConfigError: SweepConfigError, OutputExists: SweepOutputExists}


def _in_sweep() -> bool:
    return HydraConfig.initialized() and HydraConfig.get().mode.name == "MULTIRUN"


def _in_worker() -> bool:
    """True in a job of a parallel launcher (joblib, submitit, ray): no progress bars there."""
    return _in_sweep() and not str(HydraConfig.get().launcher._target_).endswith(".BasicLauncher")


def _fail(message: str, code: int = 2, error: type = ConfigError):
    # In a sweep, raise: Hydra marks this job failed, runs the others and exits non-zero at the
    # end (a SystemExit would stop the whole sweep at this job). As a CompactHydraException the
    # error is printed as its one line, after Hydra's "Error executing job with overrides" line,
    # instead of as a traceback.
    if os.environ.get("HYDRA_FULL_ERROR") == "1":
        raise error(message)
    if _in_sweep():
        raise _IN_SWEEP[error](f"kt-run: error: {message}")
    print(f"kt-run: error: {message}", file=sys.stderr)
    raise SystemExit(code)


def _progress_bar(total_seconds: float):
    """A tqdm bar over exploration seconds when stderr is a terminal; None otherwise."""
    if not sys.stderr.isatty() or os.environ.get("KT_NO_PROGRESS") or _in_worker():
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=total_seconds, unit="s", leave=False, desc="exploring")

    def update(when, _elapsed):
        bar.update(when - bar.n)

    return bar, update


def _interrupted_write_of(settings, results: Path) -> bool:
    """Is this results.csv without results.json kt's own complete write of this very job, killed
    between the two renames? Then running again rewrites the same bytes; anything else is kept."""
    from kt.results import ResultsError, read_results

    try:
        frame = read_results(results)
    except ResultsError:
        return False
    return (len(frame) == len(settings.schedule.evaluation_times())
            and set(frame["label"]) == {settings.run_label} and set(frame["seed"]) == {settings.seed})


def _damage(results: Path) -> str | None:
    """Why kt's own results.csv is unusable (cut short, edited), or None if it reads whole."""
    from kt.results import ResultsError, read_results

    try:
        read_results(results)
    except ResultsError as error:
        return str(error)
    return None


def _differences(settings, record: dict, most: int = 3) -> str:
    """`` (theirs: transfer.method='pa', ...; this job's: 'lpa', ...)``: the first keys whose
    value differs between a job folder's results.json ``record`` and this job; "" if it tells none."""
    try:
        theirs = {**record["settings"], "seed": record["seed"], "label": record["label"]}
    except (KeyError, TypeError):
        return ""
    ours = {**settings.science(), "seed": settings.seed, "label": settings.run_label}
    keys = sorted((k for k in set(theirs) | set(ours) if theirs.get(k, "unset") != ours.get(k, "unset")),
                  key=lambda k: (k not in theirs or k not in ours, k == "label", k))  # changes first
    if not keys:
        return (" (what decides the curve is the same: they differ in an option without effect here, "
                "one a warning names, or in the preset or condition name)")
    shown = keys[:most] + (["..."] if len(keys) > most else [])
    return (" (theirs: " + ", ".join(k if k == "..." else f"{k}={theirs.get(k, 'unset')!r}" for k in shown)
            + "; this job's: " + ", ".join(k if k == "..." else repr(ours.get(k, "unset")) for k in shown) + ")")


def _own_classes(settings) -> dict:
    """``{import path: module digest}`` of the classes of one's own a run uses (a model, a map)."""
    from kt.plugins import module_digest

    paths = [settings.explorer.model_class]
    if settings.transfer.method != "none":
        paths.append(settings.transfer.map_class)
    return {path: module_digest(path) for path in paths if path}


def _other_code(record: dict, settings=None) -> str:
    """`` (written by other kt code: ...)`` when a results.json ``record`` names kt sources other
    than these, or other code of a class of one's own that ``settings`` use; "" when they are
    these, or not recorded (an older kt)."""
    kt_record = record.get("kt") if isinstance(record.get("kt"), dict) else {}
    theirs, ours = kt_record.get("sources"), sources_digest()[:16]
    if theirs is not None and theirs != ours:
        return (f" (written by other kt code, sources {theirs}, this kt's {ours}: a new "
                f"{_folder_key()} runs it with this code)")
    recorded = kt_record.get("classes") if isinstance(kt_record.get("classes"), dict) else {}
    changed = [path for path, digest in (_own_classes(settings) if settings else {}).items()
               if path in recorded and recorded[path] != digest]
    if changed:
        return (f" (written by other code of {', '.join(changed)}: its module changed since; a new "
                f"{_folder_key()} runs it with this code)")
    return ""


def _folder_key() -> str:
    """The setting that chooses this job's folder: hydra.sweep.dir in a sweep, else hydra.run.dir."""
    return "hydra.sweep.dir" if _in_sweep() else "hydra.run.dir"


def _file_state(path: Path):
    """(size, mtime) of a file, None if absent: tells whether someone wrote it meanwhile."""
    try:
        stat = path.stat()
    except FileNotFoundError:
        return None
    return stat.st_size, stat.st_mtime_ns


LOCK_NAME = ".kt-run.lock"


@contextlib.contextmanager
def _folder_lock(output_dir: Path):
    """Hold an exclusive lock on the job folder's ``.kt-run.lock`` while kt-run checks that no
    one wrote results there meanwhile and writes its own: two kt-runs finishing in one folder at
    the same moment (started in the same second, or given one hydra.run.dir) cannot both pass
    the check, so the later one is refused and neither's results are lost. Without ``fcntl``, or
    on a file system without locks, the check runs unlocked, as before."""
    try:
        import fcntl

        output_dir.mkdir(parents=True, exist_ok=True)  # write_results would make it too
        handle = open(output_dir / LOCK_NAME, "a")
    except (ImportError, OSError):
        handle = None
    if handle is None:
        yield
        return
    with handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX)  # released when the file closes
        except OSError:
            pass
        yield


def _finished_meanwhile(results: Path, state_before, config_hash: str) -> bool:
    """True if another run wrote this configuration's complete results while this one ran (two
    sweeps over one folder): this run's would be the same, so it skips writing. False if the file
    is as this run found it. Another run's write of anything else refuses the run (exits)."""
    if _file_state(results) == state_before:
        return False
    if completed_config_hash(results.parent) == config_hash and _damage(results) is None:
        log.info("already complete, skipped: %s (written by another run while this one ran)", results)
        return True
    _fail(f"{results} was written by another run while this one ran; refusing to overwrite "
          "it (choose another hydra.run.dir / hydra.sweep.dir)", error=OutputExists)


def _unused_name(path: Path) -> Path:
    """``path``, or ``path-2``, ``path-3``, ... if taken: a second file kept in the same second
    replaced the first."""
    candidate, n = path, 1
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.name}-{n}")
    return candidate


def _refuse_existing(output_dir: Path, message: str) -> None:
    """Refuse a run into a folder whose results are not its own; a single run leaves the folder
    as it found it (its log lines go too)."""
    if not _in_sweep():
        _discard_unused_run_dir(output_dir)
    _fail(message, error=OutputExists)


class _BytesLogged(logging.Filter):
    """Counts the bytes this process writes through a log file's handler, so a refused run can
    take out its own lines and only when no other run wrote to that file meanwhile."""

    def __init__(self, handler: logging.FileHandler):
        super().__init__()
        self.handler, self.count = handler, 0

    def filter(self, record) -> bool:
        try:  # never stop a log line: a count it cannot make leaves the log whole
            encoding = self.handler.encoding
            if encoding in (None, "locale"):  # what open() used for the file
                encoding = locale.getpreferredencoding(False)
            text = self.handler.format(record) + self.handler.terminator
            if self.count is not None:
                self.count += len(text.encode(encoding, self.handler.errors or "strict"))
        except Exception:  # noqa: BLE001
            self.count = None  # unknown from now on
        return True


_LOGGED: dict[str, _BytesLogged] = {}  # log file (absolute path) -> its counter


def _count_logged_bytes() -> None:
    """Attach a ``_BytesLogged`` to every file handler of the root logger (Hydra's job log)."""
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler) and handler.baseFilename not in _LOGGED:
            _LOGGED[handler.baseFilename] = _BytesLogged(handler)
            handler.addFilter(_LOGGED[handler.baseFilename])


def _discard_unused_run_dir(output_dir: Path) -> None:
    """Remove what Hydra wrote into a run directory for a run that never started (a bad value,
    or results of another run there: then only this run's log lines go)."""
    before = _BEFORE_RUN if _BEFORE_RUN.get("dir") == os.path.abspath(output_dir) else {}
    log_file = output_dir / f"{HydraConfig.get().job.name}.log"
    size = before.get("logs", {}).get(log_file.name)
    results_there = (output_dir / RESULTS_NAME).exists()
    counter = _LOGGED.get(os.path.abspath(log_file))
    now = log_file.stat().st_size if log_file.is_file() else None
    # Only this run wrote to the log since kt-run looked (another single run given the same
    # hydra.run.dir may have: then every line stays, this run's too).
    alone = counter is None or (counter.count is not None and now == (size or 0) + counter.count)
    # A log there before kt-run loses only this run's lines; one this run made goes (also where
    # the folder's state is unknown and it holds no results: a run that never started). With an
    # unknown state (hydra.run.dir=${...}) beside another run's results, that run's log stays whole.
    if now is not None and alone and size is not None and now > size:
        os.truncate(log_file, size)
    elif now is not None and alone and size is None and (before or not results_there):
        log_file.unlink()
    if results_there:
        return
    if not before.get("record"):  # a record there before kt-run is someone's: left alone
        shutil.rmtree(output_dir / ".hydra", ignore_errors=True)
    if before.get("existed"):  # a folder there before kt-run, even an empty one, stays
        return
    for folder in (output_dir, *_MADE_FOR_RUN):  # only while nothing else is there
        try:
            folder.rmdir()
        except OSError:
            break


def _fail_started_run(message: str) -> None:
    """``_fail`` for a run that started: a single run's log (kt-run.log) ends with the sentence
    too, as an ERROR line (the console has it from ``_fail``; a sweep's job log from Hydra)."""
    if not _in_sweep():
        record = log.makeRecord(log.name, logging.ERROR, __file__, 0, f"kt-run: error: {message}", None, None)
        for handler in logging.getLogger().handlers:
            if isinstance(handler, logging.FileHandler):
                handler.handle(record)
    _fail(message)


def _save_record(cfg: DictConfig, output_dir: Path) -> None:
    """Hydra's record of the job (``.hydra/config.yaml``, ``hydra.yaml``, ``overrides.yaml``),
    written with the results. conf/config.yaml turns off Hydra's own write of it at the job's
    start (``hydra.output_subdir: null``): a job refused because its directory holds other
    results, or stopped by a bad value, would otherwise overwrite the record of those results."""
    from omegaconf import OmegaConf

    if not HydraConfig.initialized():
        return  # called as a function (tests, notebooks): there is no Hydra job to record
    hydra_cfg = HydraConfig.get()
    record = output_dir / ".hydra"
    record.mkdir(parents=True, exist_ok=True)
    for name, node in (("config.yaml", cfg), ("hydra.yaml", OmegaConf.create({"hydra": hydra_cfg})),
                       ("overrides.yaml", hydra_cfg.overrides.task)):
        atomic_write_text(record / name, OmegaConf.to_yaml(node))


def _config_file(group: str, name: str | None) -> Path | None:
    """The file ``group=name`` composes from: the first in Hydra's search path holding it (a
    ``--config-dir`` before kt's packaged configs); None if none does."""
    from importlib.resources import files

    if not HydraConfig.initialized() or not name:
        return None
    for source in HydraConfig.get().runtime.config_sources:
        if source.schema == "file":
            path = Path(source.path) / group / f"{name}.yaml"
        elif source.schema == "pkg" and source.path == "kt.conf":
            path = Path(str(files("kt.conf") / group / f"{name}.yaml"))
        else:
            continue
        if path.is_file():
            return path
    return None


def _chosen_robot_file_problem() -> str | None:
    """One sentence if the robot file ``robot=NAME`` chose (packaged or in a ``--config-dir``)
    lacks a source: or target: section: it composed with the schema's default arms."""
    if not HydraConfig.initialized():
        return None
    choice = HydraConfig.get().runtime.choices.get("robot")
    path = _config_file("robot", choice)
    if path is None:
        return None
    problem = _robot_file_problem(str(path), path.stat().st_mtime_ns)
    return f"robot={choice} is not allowed: {problem}" if problem else None


@functools.lru_cache(maxsize=64)
def _robot_file_problem(path: str, _mtime_ns: int) -> str | None:
    """``missing_section`` of one robot file, read once per version (OmegaConf.load: ~4 ms);
    None for a file with a defaults list or a package header, composed from more than itself."""
    from omegaconf import OmegaConf

    from kt.robots import missing_section

    if "defaults" in (text := Path(path).read_text()) or "@package" in text:
        return None
    return missing_section(OmegaConf.to_container(OmegaConf.create(text)) or {}, path)


@functools.lru_cache(maxsize=64)
def _schedule_file(path: str, _mtime_ns: int) -> dict:
    """One schedule file's keys, read once per version (OmegaConf.load: a few ms per job)."""
    from omegaconf import OmegaConf

    return OmegaConf.to_container(OmegaConf.load(path)) or {}


def _warn_of_another_robots_schedule(settings) -> None:
    """``robot=three_link`` alone runs the default schedule, the two-link robots' (1000 s,
    transfer at 180 s): warn when the chosen robot has a schedule of its own name that was not
    chosen (``schedule=``, or a preset), unless the command line set every key in which the two
    schedules differ. ``robot=three_link schedule.duration=120`` still transfers at the two-link
    schedule's 180 s: the warning names the keys that came from it."""
    if not HydraConfig.initialized():
        return
    runtime, overrides = HydraConfig.get().runtime, HydraConfig.get().overrides.task
    robot, schedule = runtime.choices.get("robot"), runtime.choices.get("schedule")
    if robot == schedule or runtime.choices.get("experiment") is not None \
            or any(o.lstrip("+~").startswith("schedule=") for o in overrides):
        return
    own_file = _config_file("schedule", robot)  # packaged, or in a --config-dir
    if own_file is None:
        return
    own = _schedule_file(str(own_file), own_file.stat().st_mtime_ns)
    given = {o.lstrip("+~").split("=")[0][len("schedule."):] for o in overrides
             if o.lstrip("+~").startswith("schedule.")}
    keys = ("duration", "eval_every") + (("transfer_at",) if settings.transfer.method != "none" else ())
    kept = [k for k in keys
            if k not in given and float(own.get(k, getattr(settings.schedule, k))) != getattr(settings.schedule, k)]
    if not kept:
        return
    if not given:
        log.warning("robot=%s runs schedule=%s (the default); its own is schedule=%s (name "
                    "schedule=%s to keep this one without this warning)", robot, schedule, robot, schedule)
        return
    log.warning("robot=%s runs schedule=%s (the default) for %s; its own is schedule=%s (name "
                "schedule=%s, or set %s, to keep this one without this warning)", robot, schedule,
                ", ".join(f"schedule.{k}={getattr(settings.schedule, k):g}" for k in kept), robot,
                schedule, " and ".join(f"schedule.{k}" for k in kept))


def run_job(cfg: DictConfig, output_dir: Path) -> Path | None:
    """Validate, run and write one job; return the results path (None if it was already done)."""
    from kt.experiment import check_threads, run

    try:
        overrides = HydraConfig.get().overrides.task if HydraConfig.initialized() else ()
        settings = settings_from_config(cfg, overrides)
        check_threads()  # also as a job's hydra.job.env_set.KT_THREADS sets it
    except ConfigError as error:
        if not _in_sweep():
            _discard_unused_run_dir(output_dir)
        _fail(str(error))
    problem = _chosen_robot_file_problem()
    if problem:
        if not _in_sweep():
            _discard_unused_run_dir(output_dir)
        _fail(problem)
    _warn_of_another_robots_schedule(settings)
    config_hash = settings.config_hash()
    results = output_dir / RESULTS_NAME
    suspect, damage = None, None  # a damaged results.csv's bytes, or those of one taken for this
    # job's interrupted write; and what is wrong with the first
    # Before the checks: results another run writes after them must differ from this state (taken
    # after them, results landing in between were overwritten unseen).
    state_before = _file_state(results)
    if results.exists() and not os.access(results, os.R_OK):
        _refuse_existing(output_dir, f"{results} cannot be read by this user, so kt-run cannot tell whose results it "
              "holds; refusing to overwrite it (fix its permissions, or choose another "
              "hydra.run.dir / hydra.sweep.dir)")
    if results.exists():
        recorded = completed_config_hash(output_dir)
        damage = _damage(results) if recorded == config_hash else None
        if recorded == config_hash and damage is None:
            log.info("already complete, skipped: %s%s", results, _other_code(read_record(output_dir), settings))
            return None
        if damage is not None:
            log.warning("%s; it holds this configuration's results, so running again (the old file "
                        "is kept beside the new one if its rows differ)", damage)
            suspect = results.read_bytes()
        elif recorded is None and _interrupted_write_of(settings, results):
            log.warning("%s has no readable results.json (an interrupted write); running again", results)
            suspect = results.read_bytes()
        elif recorded is None:
            _refuse_existing(output_dir, f"{results} was not written by kt-run for this configuration (it has no "
                  "readable results.json); refusing to overwrite it (choose another hydra.run.dir / "
                  "hydra.sweep.dir, or move it)")
        else:
            differences = _differences(settings, read_record(output_dir))
            _refuse_existing(output_dir, f"{results} already holds results of a different configuration"
                             f"{differences}; refusing to overwrite them (choose another hydra.run.dir "
                             "/ hydra.sweep.dir, or move them)")
    classes = _own_classes(settings)  # before the run: the code this process imported
    if suspect is None and (twin := _finished_twin(settings, output_dir, classes)) is not None:
        for sentence in settings.ineffective_options():  # as the run would have said them
            log.warning("%s", sentence)
        folder, text, record = twin
        with _folder_lock(output_dir):
            if _finished_meanwhile(results, state_before, config_hash):
                return None
            _save_record(cfg, output_dir)
            write_results_text(output_dir, text, record["rows"], config_hash,
                               meta={**{k: record[k] for k in ("label", "seed", "kt", "settings")},
                                     "wall_seconds": 0.0, "copied_from": folder.name})
        log.info("%s seed %d: the same run as %s, finished (they differ only in options that do "
                 "nothing here): its rows copied, not run again (its kt-run.log has the run's "
                 "warnings) -> %s", settings.run_label, settings.seed, folder.name, results)
        return results
    bar, update = _progress_bar(settings.schedule.duration)
    started = time.perf_counter()
    try:
        rows = run(settings, progress=update)
    except ConfigError as error:  # found only while running: a class of one's own misbehaving
        _fail_started_run(str(error))  # its log (and the fit's warnings) stay
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - started
    broken = [row["time"] for row in rows if not all(math.isfinite(row[c]) for c in ("reaching_rate", "mean_error"))]
    if broken:  # kt-plot would skip the file, and a rerun never find it complete: write nothing
        _fail_started_run(f"the run's evaluation at {broken[0]:g} s gave a reaching rate or mean error "
                          "that is not a number (an overflow in the model's arithmetic?); no results "
                          "were written")
    with _folder_lock(output_dir):  # the check and the writes as one step
        if _finished_meanwhile(results, state_before, config_hash):
            return None
        if suspect is not None and not same_cells(suspect, results_text(rows).encode())[0]:
            # A damaged file (perhaps edited by hand), or not this job's interrupted write after
            # all (a copied file with the same label, seed and length): kept beside the new results.
            kept = _unused_name(results.with_name(f"{RESULTS_NAME}.kept-{time.strftime('%Y%m%d-%H%M%S')}"))
            os.replace(results, kept)
            log.warning("%s held other rows than this configuration gives%s: kept as %s", results,
                        "" if damage is not None else ", so it was not this job's interrupted write",
                        kept.name)
        _save_record(cfg, output_dir)
        write_results(output_dir, rows, config_hash,
                      meta={"label": settings.run_label, "seed": settings.seed,
                            "wall_seconds": round(seconds, 3), "kt": _kt_record(classes),
                            "settings": settings.science()})
    last = rows[-1]
    log.info("%s seed %d: reaching rate %.3f at %g s (%.2f s wall) -> %s", settings.run_label,
             settings.seed, last["reaching_rate"], last["time"], seconds, results)
    return results


@functools.lru_cache(maxsize=1)
def _libraries() -> dict:
    from importlib.metadata import version

    return {name: version(name) for name in ("numpy", "scipy", "scikit-learn", "numba")}


def _kt_record(classes: dict) -> dict:
    """results.json's ``kt``: the version, a digest of kt's sources, those of the classes of
    one's own a run uses, and the versions of the libraries its numbers come from."""
    return {"version": __version__, "sources": sources_digest()[:16],
            **({"classes": classes} if classes else {}), "libraries": dict(_libraries())}


def _finished_twin(settings, output_dir: Path, classes: dict):
    """A finished job of this sweep that is this very run: ``(folder, results text, record)``,
    or None. A sweep over ``transfer=none,lpa`` and transfer times (or thresholds) makes one
    scratch job per value, identical but for an option that does nothing without transfer; the
    first to finish runs, the others take its rows. The twin must record the same settings
    (``Settings.science``, compared as JSON: 1 and 1.0 differ), label, seed, kt sources and
    library versions, and its file read whole against its checksum; only scratch jobs and jobs
    with such options look, and none with a class of one's own (a digest of its module does not
    cover the code it imports, so such jobs always run)."""
    from kt.results import ResultsError, read_results

    if not _in_sweep() or classes or (settings.transfer.method != "none" and not settings.ineffective_options()):
        return None  # a class of one's own: its module's digest does not cover what it imports
    science = json.dumps(settings.science(), sort_keys=True)  # typed: 1, 1.0 and true differ
    kt_record = _kt_record(classes)
    try:
        siblings = sorted((p, read_record(p)) for p in output_dir.parent.iterdir()
                          if p.is_dir() and p != output_dir)
    except OSError:
        return None
    # Jobs that ran before copies of them: a copy's source may since have been deleted.
    siblings.sort(key=lambda sibling: "copied_from" in sibling[1])
    for folder, record in siblings:
        if (json.dumps(record.get("settings"), sort_keys=True) != science or record.get("label") != settings.run_label
                or record.get("seed") != settings.seed or record.get("kt") != kt_record
                or not isinstance(record.get("rows"), int) or "sha256" not in record):
            continue
        try:
            frame = read_results(folder / RESULTS_NAME)  # whole, its checksum
            text = (folder / RESULTS_NAME).read_text()
        except (ResultsError, OSError, UnicodeDecodeError):
            continue
        if set(frame["experiment"].fillna("")) == {settings.experiment or ""}:
            return folder, text, record
    return None


def _leave_ctrl_c_to_the_parent() -> None:
    """In a joblib (loky) worker, ignore Ctrl-C: the terminal sends it to the whole process group,
    and each worker printed its own KeyboardInterrupt traceback under kt-run's one line. The
    parent stops the sweep and kills its workers; results are written whole at a job's end, so a
    killed job leaves none. A worker also exits once its parent is gone (``_exit_with_the_parent``)."""
    import multiprocessing

    if multiprocessing.current_process().name.startswith("LokyProcess"):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        _exit_with_the_parent()


_JOB = threading.Lock()  # held while a job runs in this process


def _run_job_held(cfg: DictConfig, output_dir: Path) -> Path | None:
    """``run_job``, in a joblib worker holding ``_JOB`` (the watch of its parent exits only
    between jobs). A function of its own: the joblib launcher pickles the task function by value
    (its module name is hydra.main's wrapper), and a lock does not pickle."""
    with _JOB if _WATCHED else contextlib.nullcontext():
        return run_job(cfg, output_dir)


_WATCHED: list[int] = []  # the parent a worker's watch thread watches


def _exit_with_the_parent() -> None:
    """A joblib worker whose parent died (``kill -9`` of kt-run alone) finishes the job in hand,
    whose results are then whole, and exits: it went on with the jobs queued for it and then
    idled for good, and a rerun clashed with it."""
    if _WATCHED:
        return
    _WATCHED.append(os.getppid())

    def watch():
        while os.getppid() == _WATCHED[0]:
            time.sleep(0.5)
        with _JOB:
            os._exit(1)

    threading.Thread(target=watch, name="kt-exit-with-the-parent", daemon=True).start()


@hydra.main(version_base="1.3", config_path="pkg://kt.conf", config_name="config")
def _hydra_entry(cfg: DictConfig) -> str:
    _leave_ctrl_c_to_the_parent()
    if not _in_sweep():
        _count_logged_bytes()
    output_dir = Path(HydraConfig.get().runtime.output_dir)
    path = _run_job_held(cfg, output_dir)
    if HydraConfig.get().mode.name == "RUN":
        print(f"results: {path or output_dir / RESULTS_NAME}")
    return JOB_SKIPPED if path is None else str(path)  # for the sweep's progress lines


CONFIG_GROUPS = ("robot", "explorer", "transfer", "schedule", "experiment")


def _check_overrides(args: list[str]) -> str | None:
    """The first override of ``args`` Hydra would reject, as one sentence; None if none is found.

    Hydra reports a wrong type (``transfer.threshold=abc``) or an unknown option
    (``robot=nope``) as a multi-line dump before any job runs. This checks the ``key=value``
    overrides against the schema and the packaged groups (and those of ``--config-dir DIR``)
    first; what it cannot judge (range sweeps' values, ``hydra.*``, another primary config,
    ``hydra.searchpath``) is left to Hydra. A key the schema does not have
    (``schedule.durations=500``, ``+transfer.treshold=0.01``) is refused here: Hydra would print a
    traceback for the first and silently add the second, which kt never reads. So are a sweep
    without ``-m`` (``transfer=pa,lpa``), which Hydra answers with a multi-line message, a ``~``
    deletion of kt's keys or groups, and an empty run or sweep folder.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError, ValidationError

    from kt.config import Settings
    from kt.robots import config_options

    if any(a.startswith(("--config-path", "-cp")) or "hydra.searchpath" in a for a in args):
        return None  # another primary config, or folders this cannot see
    extra, rest = _config_dirs(args)  # --config-dir DIR: its groups' options count too
    try:
        overrides = OverridesParser.create().parse_overrides(
            [a for a in rest if ("=" in a or a.startswith("~")) and not a.startswith("-")])
    except Exception:
        return None  # a syntax error: Hydra explains those well
    schema = OmegaConf.structured(Settings)
    multirun = _multirun(args)

    def group_options(group: str) -> list[str]:  # packaged, and those of the --config-dirs
        return sorted(set(config_options(group)).union(
            p.stem for folder in extra for p in (folder / group).glob("*.yaml")))

    # Groups first: robot=nope is the mistake to name, not a key its option would have listed.
    for override in sorted(overrides, key=lambda o: o.key_or_group not in CONFIG_GROUPS):
        key = override.key_or_group
        if ("/" in key and override.type.name == "CHANGE" and not override.is_sweep_override()
                and override.value() is None):  # hydra/launcher=null: Hydra's traceback otherwise
            return (f"{key}=null is not allowed: a config group takes one of its configs (leave "
                    f"{key} out for its default)")
        if (key in ("hydra.run.dir", "hydra.sweep.dir") and override.type.name != "DEL"
                and not override.is_sweep_override() and not str(override.value() or "").strip()):
            return (f"{key}='' is not allowed: an empty folder name writes into the current folder; "
                    f"give a path ({key}=. for the current folder)")
        if (override.type.name == "DEL" and not key.startswith("hydra") and override.package is None
                and not key.startswith(tuple(f"{m}." for m in _PARAMETER_MAPS))):  # a class's own
            # keyword argument may go: the class's default then runs.
            # ~transfer ran the schema's defaults (lpa@180) without a word; ~schedule.duration
            # and ~transfer.threshold gave Hydra's multi-line errors (the latter a wrong one).
            return (f"{override.input_line} is not allowed: kt's groups and keys cannot be deleted "
                    f"(the schema's default would run in their place); set {key}=VALUE, or leave it "
                    "out for its default")
        if override.package is not None or key.startswith("hydra") or override.type.name == "DEL":
            continue
        if override.is_sweep_override() and not multirun:
            return (f"{override.input_line} sweeps over several values, which needs -m (kt-run -m "
                    f"{shlex.quote(override.input_line)} ...: one job per value); a list value is "
                    f"written key=[a,b]")
        if (key.split(".")[0] == "conditions" and not extra and "experiment" not in _chosen_options(args)
                and (override.type.name == "CHANGE"  # Hydra: "Key 'x' is not in struct"
                     or not any(a.startswith("condition=") for a in args))):  # +conditions.x: unused
            return (f"{override.input_line} is not allowed: conditions holds a preset's named "
                    "conditions, and no preset is chosen; choose one with experiment=NAME "
                    "condition=NAME, or set the keys themselves (transfer=pa schedule.transfer_at=60)")
        if key not in CONFIG_GROUPS:
            unknown = _unknown_key(schema, key)
            if unknown:
                return unknown
        plain_parameter = _plain_parameter_override(override, extra, args)
        if plain_parameter:
            return plain_parameter
        if override.type.name not in ("CHANGE", "FORCE_ADD"):  # ++key=VALUE sets a key as key= does
            continue
        if override.is_interval_sweep():  # the basic sweeper: "does not support sweep type", a traceback
            return (f"{override.input_line} is not allowed: interval() sweeps need a sweeper that "
                    "samples (Optuna's, say); kt-run's takes lists, range() and choice()")
        glob = override.is_sweep_override() and type(override.value()).__name__ == "Glob"
        if glob and key not in CONFIG_GROUPS:  # Hydra launches 0 jobs and exits 0
            return (f"{override.input_line} is not allowed: glob() chooses among a config group's "
                    f"options ({', '.join(CONFIG_GROUPS)}), and {key} is no group")
        if override.is_sweep_override():
            try:
                if glob:  # the group's options it matches (Hydra's ConfigLoader does it later)
                    values = override.value().filter(group_options(key))
                else:
                    values = list(override.sweep_iterator())
            except Exception as error:  # noqa: BLE001 - range(0,10,0): Hydra's traceback otherwise
                return f"{override.input_line} is not allowed: {error}"
            if not values:
                return f"{override.input_line} is not allowed: it sweeps over no value, so no job would run"
        else:
            values = [override.value()]
        for value in values:
            if key in CONFIG_GROUPS:
                options = group_options(key)
                if value is None:  # Hydra: "Config group override must be a string", a traceback
                    without = " (leave it out to run without a preset)" if key == "experiment" else ""
                    return (f"{key}=null is not allowed: a config group takes one of its configs "
                            f"({', '.join(options)}){without}")
                if value not in options:
                    return f"{key}={value!r} is not allowed: valid {key} configs: {', '.join(options)}"
                continue
            try:
                updated = schema.copy()
                OmegaConf.update(updated, key, value, merge=True)
            except ValidationError as error:
                return f"{key}={value!r} is not allowed: {str(error).splitlines()[0]}"
            except (ConfigKeyError, ConfigAttributeError):
                continue  # inside a free mapping (conditions.*): Hydra decides
            written = override.input_line.partition("=")[2]
            made = OmegaConf.select(updated, key)
            # label=1e3 named the curve "1000.0": Hydra reads a number, the schema turns it to text.
            # A value the user spelt (not one range() made) must read back as one of the words given.
            if (isinstance(value, (bool, int, float)) and isinstance(made, str) and not override.is_range_sweep()
                    and made not in re.split(r"[\s,\[\]()]+", written)):
                kind = {bool: "a boolean", int: "an integer", float: "a number"}[type(value)]
                plain = re.fullmatch(r"[^()\[\]'\"]+", written)  # a word or a list of words
                plus = "+" * (len(override.input_line) - len(override.input_line.lstrip("+")))  # ++label=
                quote = (f"quote it: {plus}{key}=\"{','.join(repr(word) for word in written.split(','))}\""
                         if plain else "put each value that is text in single quotes")
                return (f"{override.input_line} is not allowed: {key} is text, and Hydra reads {value!r} "
                        f"there as {kind}, which would become {made!r}; {quote}")
    return None


_PARAMETER_MAPS = ("explorer.model_params", "transfer.map_params")  # keyword arguments of a class


def _plain_parameter_override(override, extra: list[Path], args: list[str]) -> str | None:
    """One sentence for ``explorer.model_params.NAME=VALUE`` (or ``transfer.map_params``) without
    ``++`` where a config the command reads for some option of the group does not list NAME: Hydra
    refuses to add the key with a multi-line "Key 'NAME' is not in struct" error, and in a sweep
    over options (``explorer=mine,goal_babbling``) it stops every job, those that list NAME too."""
    from importlib.resources import files

    parent, _, name = override.key_or_group.rpartition(".")
    if parent not in _PARAMETER_MAPS or not name or override.input_line.startswith("+"):
        return None
    group, field = parent.split(".")  # explorer / model_params, transfer / map_params

    def lists(node) -> bool:  # a mapping that holds field: {name: ...} at any depth
        if not isinstance(node, dict):
            return False
        if isinstance(node.get(field), dict) and name in node[field]:
            return True
        return any(lists(value) for key, value in node.items() if key != "conditions")

    chosen = _chosen_options(args)
    lacking = [option for option in chosen.get(group, [None])
               if not any(lists(content) for folder in (Path(str(files("kt.conf"))), *extra)
                          for _, _, _, content, _ in _chosen_files(folder, args, {**chosen, group: [option]}))]
    if not lacking:
        return None  # every option's configs (or a preset) list it: a plain override may change it
    line = override.input_line
    which = (f"{', '.join(f'{group}={o}' for o in lacking)} lists no {field}.{name}"
             if len(lacking) < len(chosen.get(group, [])) else f"no config this command reads lists {name}")
    return (f"{line} is not allowed: {parent} holds the keyword arguments of a class of one's own, "
            f"and a plain override changes only one a config lists ({which}); add it with ++{line}")


def _multirun(args: list[str]) -> bool:
    """Does the command line ask for a sweep (``-m``, ``--multirun``, ``hydra.mode=MULTIRUN``)?"""
    return any(a in ("-m", "--multirun") or a.lower() == "hydra.mode=multirun" for a in args)


def _config_dirs(args: list[str]) -> tuple[list[Path], list[str]]:
    """The folders ``--config-dir DIR`` / ``-cd DIR`` (or ``--config-dir=DIR``) add, and the
    arguments without them."""
    folders, rest, i = [], [], 0
    while i < len(args):
        arg = args[i]
        name, eq, value = arg.partition("=")
        if name in ("--config-dir", "-cd"):
            if not eq:
                value = args[i + 1] if i + 1 < len(args) else ""
                i += 1
            folders.append(Path(value))
        else:
            rest.append(arg)
        i += 1
    return folders, rest


def _check_config_files(args: list[str]) -> str | None:
    """One sentence for the first YAML file of a ``--config-dir`` folder that this command reads
    (``_chosen_files``) and that is not valid YAML, or, chosen as a group's option, has a key the
    schema does not have (``lenghts:``). Hydra prints a yaml traceback for the first and a
    six-line dump for the second. Files the command does not choose are not read."""
    import yaml
    from omegaconf import OmegaConf
    from omegaconf.errors import ValidationError

    from kt.config import Settings

    schema = None
    hint = "mend it or move it out of the config dir"
    for folder in _config_dirs(args)[0]:
        if not folder.is_dir():  # Hydra: "Additional config directory not found", exit 1
            return f"--config-dir {folder} is not allowed: there is no such folder"
        chosen = {path for path, *_ in _chosen_files(folder, args)}
        for arg in args:  # hydra/launcher=joblib chooses the folder's hydra/launcher/joblib.yaml too
            group, _, name = arg.partition("=")
            if group.startswith("hydra/") and name:
                chosen.add(folder / group / f"{name}.yaml")
        shadowed = _shadowed_file(folder, chosen)
        if shadowed:
            return shadowed
        for path, group, text, content, error in _chosen_files(folder, args):
            if isinstance(error, yaml.YAMLError):
                mark = getattr(error, "problem_mark", None)
                where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
                problem = getattr(error, "problem", None) or str(error).splitlines()[0]
                return f"{path} is not valid YAML{where}: {problem}; {hint}"
            if error is not None:
                return f"{path} cannot be read ({error}); {hint}"
            if content is not None and not isinstance(content, dict):
                return f"{path} is not a mapping of keys to values (it holds a {type(content).__name__}); {hint}"
            if group in (None, "experiment") or not content or "@package" in text:
                continue  # a preset, an included piece: Hydra places its keys
            # A file composed from others (defaults: [goal_babbling, _self_]) is checked on its own keys.
            content = {key: value for key, value in content.items() if key != "defaults"}
            schema = OmegaConf.structured(Settings) if schema is None else schema
            for key in _dotted_keys(content):
                unknown = _unknown_key(schema, f"{group}.{key}")
                if unknown:
                    return f"{path}: {unknown}"
            try:  # a value of the wrong type (duration: abc): Hydra's ValidationError dump
                OmegaConf.merge(schema[group], content)
            except ValidationError as error:
                key = str(getattr(error, "full_key", None) or group)  # schedule.duration
                inner = key[len(group) + 1:] if key.startswith(f"{group}.") else key
                value = OmegaConf.select(OmegaConf.create(content), inner, default=None)
                return f"{path}: {key}={value!r} is not allowed: {str(error).splitlines()[0]}; {hint}"
    return None


def _shadowed_file(folder: Path, chosen: set[Path]) -> str | None:
    """One sentence for a file of a config folder that this command chooses (``chosen``) and that
    has the path of one of kt's packaged configs (``robot/two_link.yaml``, ``config.yaml``) and
    other contents: Hydra reads kt's in its place, so an edited copy of a packaged file was never
    used, without a word (a probe). One the command does not choose is left to a command that does
    (it masked the real mistake in the file chosen)."""
    from importlib.resources import files

    packaged = files("kt.conf")

    def walk(node, parts=()):
        for child in node.iterdir():
            if child.is_dir():
                yield from walk(child, (*parts, child.name))
            elif child.name.endswith(".yaml"):
                yield (*parts, child.name), child

    for parts, source in sorted(walk(packaged)):
        mine = folder.joinpath(*parts)
        if mine not in chosen or not mine.is_file():
            continue
        try:
            if mine.read_bytes() == source.read_bytes():
                continue  # a plain copy: whichever Hydra reads, the same
        except OSError:
            pass
        rel = "/".join(parts)
        if len(parts) == 1:
            return (f"{mine} has the name of kt's own {rel}, which Hydra reads in its place, so "
                    "yours is never used; put your keys in a group option of your own instead")
        group, name = "/".join(parts[:-1]), parts[-1][:-len(".yaml")]
        return (f"{mine} has the name of kt's packaged {rel}, which Hydra reads in its place "
                f"({group}={name} is kt's), so yours is never used; give it a name of its own "
                f"({group}/{name}_mine.yaml, chosen with {group}={name}_mine)")
    return None


def _chosen_options(args: list[str]) -> dict[str, list[str]]:
    """``{group: [option, ...]}`` this command chooses: the packaged defaults, then the command
    line's ``group=option`` and choice sweeps (``group=a,b``)."""
    import yaml
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from importlib.resources import files

    chosen = {}
    for entry in yaml.safe_load((files("kt.conf") / "config.yaml").read_text())["defaults"]:
        if isinstance(entry, dict):
            chosen.update({g: [v] for g, v in entry.items() if g in CONFIG_GROUPS and v})
    try:
        overrides = OverridesParser.create().parse_overrides(
            [a for a in _config_dirs(args)[1] if "=" in a and not a.startswith("-")])
    except Exception:
        overrides = []  # Hydra explains a syntax error
    for override in overrides:
        if override.key_or_group in CONFIG_GROUPS and override.type.name == "CHANGE" and override.package is None:
            if override.is_choice_sweep():
                chosen[override.key_or_group] = [str(v) for v in override.sweep_iterator()]
            elif not override.is_sweep_override() and override.value() is not None:
                chosen[override.key_or_group] = [str(override.value())]
    return chosen


def _chosen_files(folder: Path, args: list[str], chosen: dict[str, list[str]] | None = None):
    """(path, group, text, content, error) of each file in a config folder that this command
    reads: the group options the command line names (sweeps too) or the packaged defaults choose
    (``chosen``, by default ``_chosen_options(args)``), a top-level config.yaml, and the files
    their defaults lists name, which come with group None (included pieces, placed by Hydra)."""
    import yaml

    chosen = _chosen_options(args) if chosen is None else chosen
    todo = [(folder / "config.yaml", None, False)]
    todo += [(folder / g / f"{o}.yaml", g, True) for g, options in chosen.items() for o in options]
    seen = set()
    while todo:
        path, group, direct = todo.pop(0)
        if path in seen or not path.is_file():
            continue
        seen.add(path)
        text, content, error = "", None, None
        try:
            text = path.read_text()
            content = yaml.safe_load(text)
        except (yaml.YAMLError, OSError, UnicodeDecodeError) as failure:
            error = failure
        yield path, group if direct else None, text, content, error
        for g, option in _defaults_entries(content, path.parent.name if path.parent != folder else None):
            todo.append((folder / g / f"{option}.yaml", g, False))


def _defaults_entries(content, group):
    """(group, option) of each entry of a config file's defaults list: ``name`` and ``name@pkg``
    in its own group, ``{override /robot: name}``, ``{/robot: name}``, ``{robot@pkg: name}``."""
    entries = content.get("defaults") if isinstance(content, dict) else None
    for entry in entries if isinstance(entries, list) else ():
        if isinstance(entry, str) and entry != "_self_" and group:
            yield group, entry.split("@")[0]
        elif isinstance(entry, dict):
            for key, value in entry.items():
                name = str(key).split()[-1].lstrip("/").split("@")[0]
                if isinstance(value, str) and name in CONFIG_GROUPS:
                    yield name, value


def _dotted_keys(mapping: dict, prefix: str = ""):
    """Every key of a nested mapping, dotted (``target.lengths``); into mappings only."""
    for key, value in mapping.items():
        yield f"{prefix}{key}"
        if isinstance(value, dict):
            yield from _dotted_keys(value, f"{prefix}{key}.")


def _unknown_key(schema, key: str) -> str | None:
    """One sentence if the dotted ``key`` names no field of the schema; None if it does, or if it
    lies inside a free mapping (``conditions.*``) or a list, which the schema does not fix."""
    import dataclasses

    from omegaconf import DictConfig, OmegaConf

    node, path = schema, []
    for part in key.split("."):
        if "[" in part or not isinstance(node, DictConfig) \
                or not dataclasses.is_dataclass(OmegaConf.get_type(node)):
            return None
        if part not in node:
            where = ".".join(path) or "the top level"
            return f"{key} is not a config key: {where} has {', '.join(str(k) for k in node.keys())}"
        node = node[part]
        path.append(part)
    return None


_MADE_FOR_RUN: list[Path] = []  # the run directory's parents that did not exist before kt-run
# The run directory given as hydra.run.dir as it was before kt-run: its absolute path ("dir"),
# whether it existed ("existed") and held a .hydra record ("record"), and the sizes of its log
# files ("logs").
_BEFORE_RUN: dict = {}


def _check_output_dir(args: list[str]) -> str | None:
    """One sentence if the run or sweep directory cannot be made (a file in its path, no write
    permission); Hydra would fail on it with a traceback."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    chosen = {"hydra.run.dir": None, "hydra.sweep.dir": None}
    parser = OverridesParser.create()
    for arg in args:
        if arg.lstrip("+").partition("=")[0] not in chosen:
            continue
        try:  # the folder as Hydra reads it: hydra.sweep.dir='/tmp/a,b' is /tmp/a,b, unquoted
            override = parser.parse_overrides([arg])[0]
        except Exception:  # noqa: BLE001 - Hydra says what is wrong with it
            continue
        value = None if override.is_sweep_override() else override.value()
        if isinstance(value, str) and value and "$" not in value:
            chosen[override.key_or_group] = value
    for key, value in chosen.items():
        if value is None:
            continue
        path = Path(value)
        made = [p for p in (path, *path.parents) if not p.exists()]  # to take away again
        if key == "hydra.run.dir":
            _MADE_FOR_RUN[:] = [p.absolute() for p in made[1:]]
            _BEFORE_RUN.clear()
            _BEFORE_RUN.update(dir=os.path.abspath(path), existed=path.exists(), record=(path / ".hydra").exists(),
                               logs={p.name: p.stat().st_size for p in path.glob("*.log")} if path.is_dir() else {})
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            return f"{key}={value!r} is not allowed: {error.strerror} ({error.filename})"
        finally:
            for folder in made:
                try:
                    folder.rmdir()
                except OSError:
                    break
        used = key == "hydra.sweep.dir" if _multirun(args) else key == "hydra.run.dir"
        if used and not made and not os.access(path, os.W_OK | os.X_OK):  # a colleague's sweep, say
            return f"{key}={value!r} is not allowed: this user cannot write into it ({path})"
    return None


_NO_SINGLE_JOB = ("-m", "--multirun", "-h", "--help", "--hydra-help", "-c", "--cfg", "-i", "--info",
                  "-sc", "--shell-completion")


_NO_JOB = tuple(a for a in _NO_SINGLE_JOB if a not in ("-m", "--multirun"))  # help, the config


def _check_threads(args: list[str]) -> str | None:
    """A bad ``KT_THREADS`` (kt.threads), unless no job runs (``--help``, ``--cfg job``)."""
    return None if any(a in _NO_JOB for a in args) else threads_problem()


def _check_single_preset(args: list[str]) -> str | None:
    """One sentence if a preset is named without -m and without a condition: its sweep would not
    run, and the one job of the groups as composed would be tagged with the preset's name (and
    drawn in its figure: ``experiment=fig3a`` alone is an LPA run in the PA figure)."""
    if any(a in _NO_SINGLE_JOB or a.lower() == "hydra.mode=multirun"
           or (a.startswith("condition=") and a.split("=", 1)[1] not in ("", "null")) for a in args):
        return None  # a sweep, one condition, or no job at all (help, the composed config)
    from importlib.resources import files

    from omegaconf import OmegaConf

    preset = next((a.split("=", 1)[1] for a in args if a.startswith("experiment=")), "null")
    path = files("kt.conf") / "experiment" / f"{preset}.yaml"
    if preset in ("", "null") or not path.is_file():
        return None  # no preset, or Hydra names the valid ones
    conditions = OmegaConf.load(str(path)).get("conditions") or {}
    return (f"experiment={preset} is not allowed without -m: it carries a sweep of conditions and "
            f"seeds; run it with kt-run -m experiment={preset}, or one of its conditions with "
            f"condition=NAME (valid: {', '.join(map(str, conditions))})")


def _check_jobs(args: list[str]) -> str | None:
    """One sentence if the joblib launcher is told to run a number of jobs at once it cannot use
    (``KT_JOBS=0``, ``hydra.launcher.n_jobs=abc``: joblib and OmegaConf fail with a traceback after
    the sweep directory is made; ``KT_JOBS=1000``: the sweep hangs starting its workers), or the
    basic launcher is given ``hydra.launcher.n_jobs``."""
    given = [("hydra.launcher.n_jobs", a.split("=", 1)[1]) for a in args
             if a.lstrip("+").startswith("hydra.launcher.n_jobs=")]
    if given and not any(a.startswith("hydra/launcher=") for a in args) and not _config_dirs(args)[0]:
        # the basic launcher (a preset of one's own may choose another): Hydra's dump otherwise
        return (f"hydra.launcher.n_jobs={given[0][1]} is not allowed without hydra/launcher=joblib: "
                "the basic launcher runs one job at a time (add hydra/launcher=joblib to run N at once)")
    if "hydra/launcher=joblib" not in args:
        return None
    if not given and "KT_JOBS" in os.environ:  # the default an override replaces
        given = [("KT_JOBS", os.environ["KT_JOBS"])]
    cores = _usable_cores()
    most = 4 * cores  # KT_JOBS=1000 hung a two-job sweep starting its workers
    for name, value in given:
        try:
            ok = 1 <= int(value) <= most or -cores <= int(value) <= -1
        except ValueError:
            ok = False
        if not ok:
            return (f"{name}={value!r} is not allowed: it must be how many jobs the joblib launcher "
                    f"runs at once, an integer from 1 to {most} (4 per core), or from -1 (one per "
                    f"core) to -{cores} (joblib's count of all cores but |n| - 1)")
    return None


_LAUNCHER_EXTRAS = {"ray": "ray"}  # launcher configs whose plugin is an optional extra of kt


@functools.lru_cache(maxsize=8)
def _hydra_group_options(group: str, config_dirs: tuple[str, ...]) -> list[str]:
    """The options Hydra sees for ``group`` (``hydra/launcher``): kt's, its plugins', and those of
    the ``--config-dir`` folders; [] where Hydra's internals are another shape."""
    try:
        from hydra._internal.config_repository import ConfigRepository
        from hydra._internal.utils import create_config_search_path

        search_path = create_config_search_path("pkg://kt.conf")
        for folder in config_dirs:
            search_path.append("command-line", f"file://{Path(folder).resolve()}")
        return sorted(ConfigRepository(search_path).get_group_options(group))
    except Exception:
        return []


_MODES = {"-m": "-m", "--multirun": "-m", "-c": "--cfg", "--cfg": "--cfg", "-cjob": "--cfg",
          "-chydra": "--cfg", "-call": "--cfg", "-i": "--info", "--info": "--info",
          "-sc": "--shell-completion", "--shell-completion": "--shell-completion"}


def _check_modes(args: list[str]) -> str | None:
    """One sentence for two of Hydra's modes at once (``-m --cfg job``): Hydra raises a ValueError
    with a traceback."""
    modes = {_MODES[arg.partition("=")[0]] for arg in args if arg.partition("=")[0] in _MODES}
    if len(modes) > 1:
        return (f"{' and '.join(sorted(modes))} together are not allowed: Hydra runs one of -m, --cfg, "
                "--info and --shell-completion (to see a sweep job's config: kt-run --cfg job with "
                "that job's overrides, without -m)")
    return None


def _check_launcher(args: list[str]) -> str | None:
    """One sentence if ``hydra/launcher=NAME`` (or ``hydra/sweeper=``) names a config Hydra does
    not have, or a packaged launcher whose plugin is not installed or that cannot submit from this
    machine, or a ``hydra.launcher.KEY`` kt's file for that launcher lacks; Hydra would fail on
    each with a dump or a traceback."""
    import importlib
    import shutil
    from importlib.resources import files

    import yaml

    for arg in args:  # a mistyped name (jobilb) or a plugin not installed (optuna): Hydra's dump
        key, _, name = arg.partition("=")
        if key in ("hydra/launcher", "hydra/sweeper") and name and not any(  # folders it cannot see
                a.startswith(("--config-path", "-cp")) or "hydra.searchpath" in a for a in args):
            options = _hydra_group_options(key, tuple(str(d) for d in _config_dirs(args)[0]))
            if options and name not in options:
                return (f"{key}={name!r} is not allowed: valid {key.split('/')[1]}s here: "
                        f"{', '.join(options)} (another needs its Hydra plugin installed)")
        if key == "hydra/launcher" and not _config_dirs(args)[0]:  # kt's own file, every key listed
            path = files("kt.conf") / "hydra" / "launcher" / f"{name}.yaml"
            keys = list(yaml.safe_load(path.read_text())) if path.is_file() else []
            for other in args:  # hydra.launcher.n_job=2: Hydra's "not in JobLibLauncherConf" dump
                setting = other.partition("=")[0]
                if keys and setting.startswith("hydra.launcher.") and setting.split(".")[2] not in keys:
                    return (f"{other} is not allowed: the {name} launcher has no key "
                            f"{setting.split('.')[2]} (its keys: {', '.join(k for k in keys if k != '_target_')})")
    submits = _multirun(args) and not any(  # not for help or the config (--cfg=job too)
        a.partition("=")[0] in _NO_SINGLE_JOB[2:] or a in ("-cjob", "-chydra", "-call") for a in args)
    for arg in args:
        key, _, name = arg.partition("=")
        if key == "hydra/launcher" and name == "submitit_slurm" and submits and shutil.which("srun") is None:
            # submitit asks for srun before any job is made, and fails with a traceback
            return ("hydra/launcher=submitit_slurm submits the sweep to SLURM, and this machine has "
                    "no srun on its PATH: run it on a cluster's login node (hydra/launcher=joblib "
                    "or submitit_local run a sweep here)")
        if key != "hydra/launcher" or name not in _LAUNCHER_EXTRAS:
            continue
        text = (files("kt.conf") / "hydra" / "launcher" / f"{name}.yaml").read_text()
        target = next(line.split(":", 1)[1].strip() for line in text.splitlines()
                      if line.startswith("_target_:"))
        try:
            importlib.import_module(target.rpartition(".")[0])
        except ImportError:
            return (f"hydra/launcher={name} needs its Hydra plugin, which is not installed: "
                    f"pip install \"kt[{_LAUNCHER_EXTRAS[name]}]\" (in a checkout: "
                    f".venv/bin/pip install -e \".[{_LAUNCHER_EXTRAS[name]}]\")")
    return None


_STOPPED: list[int] = []  # the signal that stopped kt-run, if not Ctrl-C


def _stop(signum, frame) -> None:
    """SIGTERM's handler: stop as Ctrl-C does (the joblib launcher then stops its workers;
    killed, kt-run left them running their queued jobs)."""
    _STOPPED.append(signum)
    raise KeyboardInterrupt


def run_main() -> None:
    """``kt-run``."""
    args = sys.argv[1:]
    message = (_check_config_files(args) or _check_overrides(args) or _check_modes(args)
               or _check_launcher(args) or _check_jobs(args) or _check_threads(args)
               or _check_output_dir(args) or _check_single_preset(args))
    if message:
        _fail(message)
    main = threading.current_thread() is threading.main_thread()  # where signals can be handled
    previous = signal.signal(signal.SIGTERM, _stop) if main else None  # kill PID: as Ctrl-C, so
    try:  # joblib's workers stop too
        _hydra_entry()
    except KeyboardInterrupt:
        # Results are written whole at a job's end, so an interrupted job left none.
        stopped = "terminated" if _STOPPED else "interrupted"
        launcher = next((a.partition("=")[2] for a in args if a.startswith("hydra/launcher=")), "")
        if _STOPPED and launcher.startswith(("submitit", "ray")):  # Ctrl-C reaches their jobs, kill PID not
            print(f"kt-run: {stopped}; the jobs {launcher} had started keep running and write their "
                  "results (stop them with Ctrl-C, kill of the process group, or scancel)", file=sys.stderr)
        else:
            print(f"kt-run: {stopped}; jobs that had not finished wrote no results", file=sys.stderr)
        raise SystemExit(128 + (_STOPPED[0] if _STOPPED else signal.SIGINT)) from None
    finally:
        if main:  # not while the interpreter shuts down
            signal.signal(signal.SIGTERM, previous)


def plot_main() -> None:
    """``kt-plot``."""
    from kt.plot import main

    raise SystemExit(main())
