"""Sweeps under Hydra's launchers: resume, refusal, determinism across launchers, kill -9.

Every test runs ``kt-run -m`` as a process of its own in ``tmp_path`` with an explicit
``hydra.sweep.dir`` and a tiny schedule (60 s of exploration, evaluated at 0, 30, 60 s), so each
job takes a fraction of a second. ``kt(...)`` forks kt-run from a process that has imported kt
already, without Python's start-up (tests/forked_run.py); runs given a terminal, interrupted or
killed start the console script anew.
"""

from __future__ import annotations

import fcntl
import importlib.util
import os
import pty
import re
import shutil
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path

import forked_run
import pytest
from omegaconf import OmegaConf

from kt.results import completed_config_hash, read_results
from kt.sweep import LEDGER_PREFIX, count_sweep_jobs, progress_line

TINY = ["schedule.duration=60", "schedule.eval_every=30", "schedule.transfer_at=30"]
ROWS = 3  # evaluations at 0, 30 and 60 s
SUBDIR = "schedule.duration=60,schedule.eval_every=30,schedule.transfer_at=30,seed={seed}"


def _kt_run() -> str:
    beside = Path(sys.executable).with_name("kt-run")
    found = str(beside) if beside.exists() else shutil.which("kt-run")
    if not found:
        pytest.skip("kt-run is not installed")
    return found


def _env(progress: bool = False) -> dict:
    env = dict(os.environ)
    env.pop("HYDRA_FULL_ERROR", None)
    env.pop("KT_JOBS", None)
    if progress:
        env.pop("KT_NO_PROGRESS", None)
    else:
        env["KT_NO_PROGRESS"] = "1"
    return env


def kt(cwd: Path, sweep: Path, *overrides: str, check: bool = True, tty: bool = False,
       timeout: float = 240) -> subprocess.CompletedProcess:
    """``kt-run -m OVERRIDES`` into ``sweep``; ``tty`` gives it a terminal for stdout and stderr."""
    args = [_kt_run(), "-m", *overrides, *TINY, f"hydra.sweep.dir={sweep}"]
    if not tty:
        done = forked_run.run(args, cwd=cwd, env=_env(), timeout=timeout)
        output = done.stdout + done.stderr
    else:
        master, slave = pty.openpty()
        # a real terminal's size: tqdm draws nothing on a 0-column terminal
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 120, 0, 0))
        process = subprocess.Popen(args, cwd=cwd, env=_env(progress=True), stdin=subprocess.DEVNULL,
                                   stdout=slave, stderr=slave)
        os.close(slave)
        chunks = []

        def read():
            while True:
                try:
                    data = os.read(master, 65536)
                except OSError:  # EIO: every holder of the terminal has gone
                    return
                if not data:
                    return
                chunks.append(data)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        returncode = process.wait(timeout=timeout)
        reader.join(timeout=10)
        os.close(master)
        output = b"".join(chunks).decode(errors="replace")
        done = subprocess.CompletedProcess(args, returncode, output, "")
    if check and done.returncode != 0:
        raise AssertionError(f"kt-run exited {done.returncode}:\n{output[-4000:]}")
    done.output = output
    return done


def job_dir(sweep: Path, seed: int) -> Path:
    return sweep / SUBDIR.format(seed=seed)


def results_bytes(sweep: Path, seeds) -> dict:
    return {seed: (job_dir(sweep, seed) / "results.csv").read_bytes() for seed in seeds}


def stamps(sweep: Path, seeds) -> dict:
    return {(seed, name): (job_dir(sweep, seed) / name).stat().st_mtime_ns
            for seed in seeds for name in ("results.csv", "results.json")}


def completed(sweep: Path) -> list:
    return sorted(p.parent.name for p in sweep.glob("*/results.json"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    """An uninterrupted basic-launcher sweep of seeds 0-5: the bytes every other sweep must match.

    It runs with a terminal, so it also shows that a basic sweep draws a progress bar per run.
    """
    base = tmp_path_factory.mktemp("reference")
    done = kt(base, base / "sweep", "seed=range(6)", tty=True)
    assert "exploring" in done.output, "no tqdm bar in a terminal under the basic launcher"
    assert len(list((base / "sweep").glob("*/results.csv"))) == 6
    assert "sweep: 6/6 jobs done, " in done.output
    REFERENCE_SWEEP[0] = base / "sweep"
    return results_bytes(base / "sweep", range(6))


REFERENCE_SWEEP: list = [None]


def test_basic_sweep_skips_finished_jobs_and_reruns_only_missing_ones(tmp_path, reference):
    # the reference fixture ran this sweep once (6 jobs); rerun it in a copy (mtimes kept)
    sweep = tmp_path / "sweep"
    shutil.copytree(REFERENCE_SWEEP[0], sweep, copy_function=shutil.copy2)
    seeds = range(6)
    assert len(list(sweep.glob("*/results.csv"))) == 6
    before = stamps(sweep, seeds)

    again = kt(tmp_path, sweep, "seed=range(6)")
    assert again.output.count("already complete, skipped") == 6
    assert "sweep: 6/6 jobs done (6 skipped)" in again.output
    assert stamps(sweep, seeds) == before

    (job_dir(sweep, 2) / "results.csv").unlink()
    # a kill between the renames of results.csv and results.json: the job is not complete
    (job_dir(sweep, 4) / "results.json").unlink()
    # a results.csv cut short after kt wrote it: run again, and counted as run, not skipped
    cut = job_dir(sweep, 5) / "results.csv"
    cut.write_bytes(b"".join(cut.read_bytes().splitlines(keepends=True)[:-1]))
    third = kt(tmp_path, sweep, "seed=range(6)")
    assert third.output.count("already complete, skipped") == 3
    assert "sweep: 6/6 jobs done (3 skipped)" in third.output
    assert "so running again" in third.output
    assert "seed=4/results.csv has no readable results.json (an interrupted write); running again" \
        in third.output
    after = stamps(sweep, seeds)
    rerun = (2, 4, 5)
    assert {k: v for k, v in after.items() if k[0] not in rerun} == \
        {k: v for k, v in before.items() if k[0] not in rerun}
    assert results_bytes(sweep, seeds) == reference
    assert all(completed_config_hash(job_dir(sweep, s)) for s in seeds)


def test_job_dir_with_results_of_another_config_is_refused(tmp_path, reference):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    # seed 1's job directory holds the results of seed 0: a different configuration.
    shutil.copytree(job_dir(REFERENCE_SWEEP[0], 0), job_dir(sweep, 1), copy_function=shutil.copy2)
    before = (job_dir(sweep, 1) / "results.csv").read_bytes(), stamps(sweep, [1])
    done = kt(tmp_path, sweep, "seed=1,2", check=False)
    assert done.returncode != 0
    # ... and says what differs (it said only "a different configuration")
    assert re.search(r"seed=1/results\.csv already holds results of a different configuration "
                     r"\(theirs: seed=0; this job's: 1\); refusing to overwrite them", done.output), done.output[-3000:]
    assert "Traceback" not in done.output, done.output[-3000:]
    assert ((job_dir(sweep, 1) / "results.csv").read_bytes(), stamps(sweep, [1])) == before
    # the refusal fails that job only: the rest of the sweep still ran
    assert (job_dir(sweep, 2) / "results.csv").read_bytes() == reference[2]


def test_a_bad_value_fails_its_job_with_one_line_and_the_others_run(tmp_path):
    sweep = tmp_path / "sweep"
    done = kt(tmp_path, sweep, "seed=0", "explorer.noise=0.05,-1,-2", check=False)
    assert done.returncode != 0
    assert "Traceback" not in done.output, done.output[-3000:]
    errors = [line for line in done.output.splitlines() if line.startswith("kt-run: error: ")]
    assert len(errors) == 1 and re.match(r"kt-run: error: explorer\.noise=-1(\.0)? is not allowed",
                                         errors[0]), done.output[-3000:]
    assert len(list(sweep.glob("*/results.csv"))) == 1
    # Hydra prints the first failure's reason only: every failed job logs its own, in its log too
    for value in ("-1", "-2"):
        assert re.search(rf"\[ERROR\] - sweep: job \d \(.*explorer\.noise={value}.*\) failed: "
                         rf"kt-run: error: explorer\.noise={value}(\.0)? is not allowed", done.output), \
            done.output[-3000:]
        log = next(sweep.glob(f"*explorer.noise={value}*/kt-run.log")).read_text()
        assert f"explorer.noise={value}" in log and "failed: kt-run: error:" in log
    assert "sweep: 3/3 jobs done (2 failed)" in done.output
    assert not list(sweep.glob(f"{LEDGER_PREFIX}*")), "a progress ledger was left behind"


def test_a_sweeps_identical_scratch_jobs_run_once_and_the_others_take_its_rows(tmp_path):
    """transfer=none,lpa over two thresholds makes two scratch jobs that differ only in the
    threshold, which does nothing without transfer: both ran. Now the second takes the first's
    rows, byte for byte; a twin from other kt code, or one whose file is damaged (in a folder of
    the sweep but not one of this command's jobs), is not taken."""
    import json

    sweep = tmp_path / "sweep"
    done = kt(tmp_path, sweep, "transfer=none,lpa", "transfer.threshold=0.005,0.01", "seed=0")
    scratch = sorted(sweep.glob("*transfer=none*"))
    assert len(scratch) == 2 and done.output.count("its rows copied, not run again") == 1
    first, second = (json.loads((d / "results.json").read_text()) for d in scratch)
    copied, ran = (second, first) if "copied_from" in second else (first, second)
    assert copied["copied_from"] == (scratch[0] if copied is second else scratch[1]).name
    assert "copied_from" not in ran and copied["settings"] == ran["settings"]
    assert (scratch[0] / "results.csv").read_bytes() == (scratch[1] / "results.csv").read_bytes()
    assert done.output.count("so transfer.threshold") == 2  # each job says its option does nothing
    for case in ("other_code", "damaged"):
        again = tmp_path / case
        source = next(d for d in scratch if "copied_from" not in json.loads((d / "results.json").read_text()))
        shutil.copytree(source, again / source.name)
        record_path = again / source.name / "results.json"
        if case == "other_code":
            record = json.loads(record_path.read_text())
            record["kt"]["sources"] = "0" * 16
            record_path.write_text(json.dumps(record))
        else:
            csv = again / source.name / "results.csv"
            csv.write_text(csv.read_text().replace("scratch", "scratcH", 1))
        other = "0.01" if "threshold=0.005" in source.name else "0.005"  # the twin is not rerun
        out = kt(tmp_path, again, "transfer=none", f"transfer.threshold={other}", "seed=0").output
        assert "its rows copied" not in out and "sweep: 1/1 jobs done" in out, case
        assert not any("copied_from" in json.loads(p.read_text()) for p in again.glob("*/results.json"))
    assert set(copied["kt"]["libraries"]) == {"numpy", "scipy", "scikit-learn", "numba"}


def test_jobs_with_a_model_of_ones_own_always_run_never_copy_a_twin(tmp_path):
    """A digest of a class's module does not cover the helpers it imports (a review edited one
    between two jobs and the second took the first's old rows): such jobs always run."""
    tests = Path(__file__).resolve().parent
    env = {**_env(), "PYTHONPATH": os.pathsep.join([str(tests), os.environ.get("PYTHONPATH", "")])}
    args = [_kt_run(), "-m", "transfer=none", "transfer.threshold=0.005,0.01", "seed=0", *TINY,
            "explorer.model_class=models_of_our_own.Affine", f"hydra.sweep.dir={tmp_path / 'own'}"]
    done = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "rows copied" not in done.stdout + done.stderr
    assert len(list((tmp_path / "own").glob("*/results.csv"))) == 2


def test_joblib_matches_basic_and_draws_no_bars_in_workers(tmp_path, reference):
    sweep = tmp_path / "sweep"
    done = kt(tmp_path, sweep, "seed=range(4)", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
              tty=True)
    assert "Joblib.Parallel(n_jobs=2" in done.output
    assert "exploring" not in done.output, "a joblib worker drew a progress bar"
    assert "sweep: 4/4 jobs done" in done.output
    assert results_bytes(sweep, range(4)) == {s: reference[s] for s in range(4)}


@pytest.mark.slow
def test_submitit_local_sweep_of_four_jobs(tmp_path, reference):
    sweep = tmp_path / "sweep"
    done = kt(tmp_path, sweep, "seed=range(4)", "hydra/launcher=submitit_local")
    assert "Submitit 'local' sweep output dir" in done.output
    assert "sweep: 4/4 jobs done" in done.output
    assert results_bytes(sweep, range(4)) == {s: reference[s] for s in range(4)}


@pytest.mark.slow
def test_submitit_local_failures_are_said_on_the_console(tmp_path):
    """submitit's jobs print into .submitit/, not to the console: kt's main process relays each
    failed job's line from the progress ledger."""
    done = kt(tmp_path, tmp_path / "sweep", "seed=0", "explorer.noise=0.05,-1",
              "hydra/launcher=submitit_local", check=False)
    assert done.returncode != 0
    assert re.search(r"sweep: job \d \(.*explorer\.noise=-1.*\) failed: kt-run: error: "
                     r"explorer\.noise=-1(\.0)? is not allowed", done.output), done.output[-3000:]
    assert not list((tmp_path / "sweep").glob(f"{LEDGER_PREFIX}*"))


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None,
                    reason='hydra-ray-launcher is not installed (.venv/bin/pip install -e ".[ray]")')
def test_ray_sweep_of_four_jobs(tmp_path, reference):
    sweep = tmp_path / "sweep"
    done = kt(tmp_path, sweep, "seed=range(4)", "hydra/launcher=ray",
              "hydra.launcher.ray.init.num_cpus=2")
    assert "Ray Launcher is launching 4 jobs" in done.output
    assert "sweep: 4/4 jobs done" in done.output
    assert results_bytes(sweep, range(4)) == {s: reference[s] for s in range(4)}


def test_kill_9_of_the_process_group_then_rerun_completes_identically(tmp_path, reference):
    sweep = tmp_path / "sweep"
    args = [_kt_run(), "-m", "seed=range(6)", *TINY, f"hydra.sweep.dir={sweep}"]
    process = subprocess.Popen(args, cwd=tmp_path, env=_env(), stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(completed(sweep)) < 2 and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        os.killpg(process.pid, signal.SIGKILL)
    finally:
        process.wait(timeout=30)
    finished = completed(sweep)
    assert 2 <= len(finished) < 6, f"the kill came too late or too early: {finished}"
    for path in sweep.glob("*/results.csv"):  # never a truncated results.csv
        assert len(read_results(path)) == ROWS
    done_seeds = [int(name.rsplit("=", 1)[1]) for name in finished]
    before = stamps(sweep, done_seeds)

    rerun = kt(tmp_path, sweep, "seed=range(6)")
    assert rerun.output.count("already complete, skipped") == len(done_seeds)
    assert f"sweep: 6/6 jobs done ({len(done_seeds)} skipped)" in rerun.output
    assert stamps(sweep, done_seeds) == before, "a finished job was run again"
    assert results_bytes(sweep, range(6)) == reference
    assert all(completed_config_hash(job_dir(sweep, s)) for s in range(6))
    assert not list(sweep.glob(f"{LEDGER_PREFIX}*")), "a progress ledger was left behind"


def assert_process_group_ends(process, seconds=30):
    """The sweep's processes (workers, loky's resource tracker) are gone within ``seconds``."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            os.killpg(process.pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    pytest.fail(f"a process of the stopped sweep was still running {seconds} s later")


def test_ctrl_c_of_a_joblib_sweep_is_one_line_and_the_rerun_completes_identically(tmp_path,
                                                                                 reference):
    """Ctrl-C reaches the whole process group: the workers leave it to the parent (now and then
    a busy worker printed a KeyboardInterrupt traceback), which says one line, exits 130 and
    leaves no worker behind; the rerun completes the sweep with the uninterrupted bytes."""
    sweep = tmp_path / "sweep"
    args = [_kt_run(), "-m", "seed=range(6)", *TINY, f"hydra.sweep.dir={sweep}",
            "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    # As from a terminal: Python turns SIGINT into KeyboardInterrupt only if it did not inherit
    # SIG_IGN, which a shell's background job (nohup ... &, some CI runners) hands down.
    process = subprocess.Popen(args, cwd=tmp_path, env=_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not completed(sweep) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    if process.poll() is not None:
        pytest.fail(f"the sweep ended before the interrupt:\n{process.stdout.read()[-2000:]}")
    os.killpg(process.pid, signal.SIGINT)
    output = process.communicate(timeout=60)[0]
    assert process.returncode == 130, output[-2000:]
    assert "kt-run: interrupted; jobs that had not finished wrote no results" in output
    assert "Traceback" not in output and "KeyboardInterrupt" not in output, output[-3000:]
    assert_process_group_ends(process)
    for path in sweep.glob("*/results.csv"):
        assert len(read_results(path)) == ROWS
    kt(tmp_path, sweep, "seed=range(6)")
    assert results_bytes(sweep, range(6)) == reference


@pytest.mark.parametrize("stop", [signal.SIGTERM, signal.SIGKILL])
def test_killing_only_kt_run_of_a_joblib_sweep_leaves_no_worker_and_the_rerun_completes(tmp_path, reference, stop):
    """``kill PID`` (the README's way to stop a sweep) or ``kill -9 PID`` of kt-run alone, not of
    its process group: its joblib workers went on with their queued jobs and then idled for good
    (a rerun clashed with them). SIGTERM now stops kt-run as Ctrl-C does (exit 143); a worker
    whose parent died finishes the job in hand and exits."""
    sweep = tmp_path / "sweep"
    args = [_kt_run(), "-m", "seed=range(6)", *TINY, f"hydra.sweep.dir={sweep}",
            "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    process = subprocess.Popen(args, cwd=tmp_path, env=_env(), stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True)
    deadline = time.monotonic() + 120
    while not completed(sweep) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    if process.poll() is not None:
        pytest.fail(f"the sweep ended before the signal:\n{process.stdout.read()[-2000:]}")
    os.kill(process.pid, stop)
    output = process.communicate(timeout=60)[0]
    if stop == signal.SIGTERM:
        assert process.returncode == 143, output[-2000:]
        assert "kt-run: terminated; jobs that had not finished wrote no results" in output
        assert "Traceback" not in output, output[-3000:]
    assert_process_group_ends(process)
    for path in sweep.glob("*/results.csv"):
        assert len(read_results(path)) == ROWS
    assert not list(sweep.glob("*/.results.csv-*.tmp"))
    kt(tmp_path, sweep, "seed=range(6)")
    assert results_bytes(sweep, range(6)) == reference


def test_a_loky_worker_ignores_ctrl_c_and_the_main_process_does_not(monkeypatch):
    """What the test above cannot show every time (the traceback came now and then)."""
    import multiprocessing

    from kt.cli import _leave_ctrl_c_to_the_parent

    monkeypatch.setattr("kt.cli._exit_with_the_parent", lambda: None)  # no watch of pytest's parent
    before = signal.getsignal(signal.SIGINT)
    try:
        _leave_ctrl_c_to_the_parent()
        assert signal.getsignal(signal.SIGINT) is before  # the main process keeps Ctrl-C
        monkeypatch.setattr(multiprocessing.current_process(), "name", "LokyProcess-3")
        _leave_ctrl_c_to_the_parent()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)


def test_count_sweep_jobs_follows_the_basic_sweeper():
    def config(task, params=None, target="hydra._internal.core_plugins.basic_sweeper.BasicSweeper"):
        return OmegaConf.create({"hydra": {"sweeper": {"_target_": target, "max_batch_size": None,
                                                       "params": params},
                                           "overrides": {"task": task}}})

    assert count_sweep_jobs(config(["seed=range(10)", "transfer=lpa",
                                    "schedule.transfer_at=60,120,180,240"])) == 40
    fig3b = {"seed": "range(10)", "condition": "scratch,lpa@60,lpa@120,lpa@180,lpa@240"}
    assert count_sweep_jobs(config(["experiment=fig3b"], fig3b)) == 50
    assert count_sweep_jobs(config(["experiment=fig3b", "seed=0,1"], fig3b)) == 10
    assert count_sweep_jobs(config([])) == 1
    assert count_sweep_jobs(config(["seed=1,2"], target="some.OtherSweeper")) is None


def test_progress_line():
    assert progress_line(12, 40, 8, 4, 0, 35.2, 2.9) == \
        "sweep: 12/40 jobs done (4 skipped), 35 s elapsed, ~81 s left"
    assert progress_line(1, 40, 1, 0, 0, 9.0) == "sweep: 1/40 jobs done, 9 s elapsed"
    assert progress_line(30, 40, 30, 0, 0, 4000, 400) == \
        "sweep: 30/40 jobs done, 66 min 40 s elapsed, ~66 min 40 s left"
    assert progress_line(3, None, 3, 0, 0, 9) == "sweep: 3 jobs done, 9 s elapsed"
    assert progress_line(40, 40, 39, 0, 1, 100) == "sweep: 40/40 jobs done (1 failed), 100 s elapsed"


def test_a_sweep_over_presets_names_each_presets_folder():
    """`kt-run -m experiment=fig3a,fig3b ...` said "2 jobs in outputs/sweeps/custom", where only
    multirun.yaml goes: each job's folder is its preset's."""
    from omegaconf import OmegaConf

    from kt.sweep import _job_dirs

    def config(task, sweep_dir="outputs/sweeps/${experiment}"):
        return OmegaConf.create({"experiment": "custom", "hydra": {"sweep": {"dir": sweep_dir},
                                                                   "overrides": {"task": task}}})

    where = _job_dirs(config(["experiment=fig3a,fig3b", "seed=0"]))
    assert where.startswith(f"{Path('outputs/sweeps/fig3a').absolute()}, {Path('outputs/sweeps/fig3b').absolute()}")
    assert where.endswith(f"(this sweep's own record: {Path('outputs/sweeps/custom').absolute()})")
    assert _job_dirs(config(["seed=0,1"])) is None
    assert _job_dirs(config(["experiment=fig3a,fig3b"], sweep_dir="/tmp/mine")) is None
