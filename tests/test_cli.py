"""kt-run as a user runs it (a process of its own, from another directory): every bad input
ends in one clear line, a non-zero exit, no traceback and no results; the same seed gives
byte-identical results.csv; and no run overwrites another run's results.

The processes of each group run concurrently (module fixtures). Most are forked from a process
that has imported kt already (tests/forked_run.py), which saves each the interpreter's start-up;
the console-script checks below start kt-run anew.
"""

from __future__ import annotations

import json
import os
import re
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import forked_run
import pytest

from kt.results import META_NAME, RESULTS_NAME, load_all, write_results

SMALL = ("schedule.duration=60", "schedule.eval_every=30", "schedule.transfer_at=30")
WORKERS = max(2, (os.cpu_count() or 2) + 1)
FOREIGN = b"label,seed\nsomeone else's,7\n"  # a results.csv kt-run did not write


@dataclass(frozen=True)
class Bad:
    """A mistyped or impossible input and what its one line must name."""

    override: tuple
    key: str           # the config key the line names
    value: str         # the offending value as it appears in the line
    allowed: str       # regex: what the line says is allowed
    valid: tuple = ()  # names that must be listed (unknown config names)
    lenient: tuple = ()  # (key, value) the current message names, when it differs from the ideal
    xfail: str = ""    # why the strict one-line check fails today

    @property
    def id(self):
        return " ".join(self.override)


HYDRA_DUMP = ("Hydra prints a multi-line OmegaConf dump (and 'Config search path' / "
              "HYDRA_FULL_ERROR lines) before kt's validation runs")
BAD = [
    Bad(("schedule.duration=-5",), "schedule.duration", "-5", "positive"),
    Bad(("schedule.eval_every=0",), "schedule.eval_every", "0", "positive"),
    Bad(("schedule.transfer_at=2000",), "schedule.transfer_at", "2000", r"inside the run.*1000"),
    Bad(("schedule.transfer_at=0",), "schedule.transfer_at", "0", "inside the run"),
    Bad(("transfer.threshold=-1",), "transfer.threshold", "-1", "positive"),
    Bad(("transfer.threshold=abc",), "transfer.threshold", "abc", "(?i)number|float"),
    Bad(("seed=abc",), "seed", "abc", "(?i)integer"),
    Bad(("explorer.k=0",), "explorer.k", "0", "from 1 to 1000"),
    Bad(("explorer.k=5000",), "explorer.k", "5000", "from 1 to 1000"),
    Bad(("explorer.noise=-0.1",), "explorer.noise", "-0.1", ">= 0"),
    Bad(("robot.target.lengths=[0.7,-0.4]",), "robot.target.lengths", "-0.4", "positive"),
    Bad(("robot.target.joint_limits=[[0,-1],[0.4,2.9]]",), "robot.target.joint_limits", "-1",
        "lower < upper"),
    Bad(("robot.target.lengths=[0.7]",), "robot.target.lengths", "[0.7]", "joint|link",
        lenient=("robot.target.joint_limits", "1 link")),
    Bad(("robot=nonexistent",), "robot", "nonexistent", "valid", ("three_link", "two_link")),
    Bad(("transfer=nonexistent",), "transfer", "nonexistent", "valid", ("lpa", "none", "pa")),
    Bad(("experiment=nonexistent",), "experiment", "nonexistent", "valid",
        ("fig3a", "fig3b", "fig4", "fig5")),
    Bad(("explorer=nonexistent",), "explorer", "nonexistent", "valid", ("goal_babbling",)),
    Bad(("seed=-1",), "seed", "-1", "from 0 to"),
    # A group set to null was Hydra's "Config group override must be a string" traceback.
    Bad(("transfer=null",), "transfer", "null", "one of its configs", ("lpa", "none", "pa")),
    Bad(("experiment=null",), "experiment", "null", "one of its configs", ("leave it out",)),
    Bad(("hydra/launcher=null",), "hydra/launcher", "null", "one of its configs"),
    Bad(("--config-dir", "/no/such/folder"), "--config-dir /no/such/folder", "", "no such folder"),
    # Hydra: "Key 'ridge' is not in struct", a multi-line error with exit 1
    Bad(("explorer.model_params.ridge=5",), "explorer.model_params.ridge", "5",
        r"add it with \+\+explorer.model_params.ridge=5"),
    Bad(("explorer.goal_region=sphere",), "explorer.goal_region", "sphere", "valid",
        ("box", "workspace")),
    Bad(("transfer.c_min=0",), "transfer.c_min", "0", "positive"),
    Bad(("condition=unknown",), "condition", "unknown", "valid conditions"),
    Bad(("experiment=fig3a", "condition=unknown"), "condition", "unknown", "valid conditions",
        ("scratch", "pa@60", "pa@240")),
    # Without -m a preset's sweep does not run; its one job was tagged fig3a and drawn in Fig. 3a.
    Bad(("experiment=fig3a",), "experiment", "fig3a", "without -m", ("condition=NAME", "pa@60", "scratch")),
    # A condition's own key overridden: the condition won, silently (an LPA run filed as PA).
    Bad(("experiment=fig3b", "condition=lpa@180", "transfer=pa"), "transfer", "pa",
        "not allowed with condition=lpa@180", ("transfer.method='lpa'",)),
    Bad(("experiment=fig3b", "condition=lpa@180", "schedule.transfer_at=100"), "schedule.transfer_at",
        "100", "not allowed with condition=lpa@180", ("schedule.transfer_at=180",)),
    # A misspelled key: Hydra printed a traceback for the first and added the second unread.
    Bad(("schedule.durations=500",), "schedule.durations", "schedule.durations",
        "not a config key", ("duration", "eval_every", "transfer_at")),
    Bad(("+transfer.treshold=0.01",), "transfer.treshold", "transfer.treshold",
        "not a config key", ("threshold",)),
    # A sweep without -m: Hydra's multi-line "Ambiguous value" message.
    Bad(("transfer=pa,lpa",), "transfer", "pa,lpa", "needs -m", ("kt-run -m transfer=pa,lpa",)),
    Bad(("seed=range(3)",), "seed", "range(3)", "needs -m", ("kt-run -m 'seed=range(3)'",)),
]


# One class of each: a kt range check, Hydra's type check, Hydra's unknown group option, and a
# preset's condition. These run through the console script (real_bad_runs says how); the full
# table goes through DRIVER.
ONE_OF_EACH_CLASS = ("schedule.transfer_at=2000", "transfer.threshold=abc", "robot=nonexistent",
                     "experiment=fig3a condition=unknown")

# kt-run's entry point called once per case in ONE Python process: the same code and the same
# output as the console script (the test below compares them), without paying the imports
# (hydra, numba, scikit-learn, pandas: about 1-2 s of CPU) once per case.
DRIVER = r"""
import contextlib, io, json, os, sys, traceback
from hydra.core.global_hydra import GlobalHydra
import kt.cli
results = []
for case in json.loads(sys.stdin.read()):
    os.chdir(case["cwd"])
    GlobalHydra.instance().clear()
    sys.argv = ["kt-run", *case["args"]]
    stdout, stderr, code = io.StringIO(), io.StringIO(), 0
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            kt.cli.run_main()
        except SystemExit as exit:
            code = exit.code if isinstance(exit.code, int) else 1
        except BaseException:
            traceback.print_exc()
            code = 1
    results.append({"returncode": code, "stdout": stdout.getvalue(), "stderr": stderr.getvalue()})
print(json.dumps(results))
"""


def run_driver(cases):
    """``cases``: [(cwd, args)] -> [SimpleNamespace(returncode, stdout, stderr)], in order."""
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    env["KT_NO_PROGRESS"] = "1"
    payload = json.dumps([{"cwd": str(cwd), "args": [*args, f"hydra.run.dir={cwd / 'run'}"]}
                          for cwd, args in cases])
    done = forked_run.run([sys.executable, "-c", DRIVER], input=payload, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    return [SimpleNamespace(**r) for r in json.loads(done.stdout.splitlines()[-1])]


def output_lines(result):
    return [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]


def run_concurrently(kt_run, jobs, fresh=()):
    """``jobs``: {name: (cwd, overrides, env)} -> {name: CompletedProcess}; the jobs named in
    ``fresh`` start the console script anew, the others are forked (tests/forked_run.py)."""
    with ThreadPoolExecutor(WORKERS) as pool:
        futures = {name: pool.submit(kt_run, cwd, *overrides, env=env, fresh=name in fresh)
                   for name, (cwd, overrides, env) in jobs.items()}
        return {name: future.result() for name, future in futures.items()}


def assert_failed_cleanly(cwd, result):
    text = result.stdout + result.stderr
    assert result.returncode != 0, text
    assert "Traceback" not in text
    assert not list(cwd.rglob(RESULTS_NAME)) and not list(cwd.rglob(META_NAME))
    assert {p.name for p in cwd.iterdir()} <= {"run"}, "kt-run wrote outside hydra.run.dir"


# ----------------------------------------------------------------------------- bad input
@pytest.fixture(scope="module")
def bad_runs(tmp_path_factory):
    """Every BAD case through kt-run's entry point: {id: (cwd, result)}."""
    cases = [(tmp_path_factory.mktemp("bad"), bad.override) for bad in BAD]
    results = run_driver(cases)
    return {bad.id: (cwd, result) for bad, (cwd, _), result in zip(BAD, cases, results)}


@pytest.fixture(scope="module")
def real_bad_runs(kt_run, tmp_path_factory):
    """One case of each class, and HYDRA_FULL_ERROR=1, through the installed console script."""
    jobs = {name: (tmp_path_factory.mktemp("real"), tuple(name.split()), None)
            for name in ONE_OF_EACH_CLASS}
    jobs["full error"] = (tmp_path_factory.mktemp("full"), ("schedule.duration=-5",),
                          {"HYDRA_FULL_ERROR": "1"})
    # the console script started anew for two of them, the others forked (tests/forked_run.py)
    results = run_concurrently(kt_run, jobs, fresh=(ONE_OF_EACH_CLASS[0], "full error"))
    return {name: (jobs[name][0], result) for name, result in results.items()}


@pytest.mark.parametrize("name", ONE_OF_EACH_CLASS)
def test_the_console_script_fails_cleanly_and_prints_what_the_table_records(
        real_bad_runs, bad_runs, name):
    cwd, result = real_bad_runs[name]
    assert_failed_cleanly(cwd, result)
    _, driven = bad_runs[name]
    assert (result.returncode, result.stdout, result.stderr) == (
        driven.returncode, driven.stdout, driven.stderr)


@pytest.mark.parametrize("bad", BAD, ids=lambda b: b.id)
def test_bad_input_fails_cleanly_and_writes_no_results(bad_runs, bad):
    cwd, result = bad_runs[bad.id]
    assert_failed_cleanly(cwd, result)
    text = result.stdout + result.stderr
    key, value = bad.lenient or (bad.key, bad.value)
    assert any(key in line and value in line for line in output_lines(result)), text
    for name in bad.valid:
        assert name in text, f"{name!r} is not among the valid names listed:\n{text}"


@pytest.mark.parametrize("bad", [
    pytest.param(b, marks=pytest.mark.xfail(reason=b.xfail, strict=True)) if b.xfail else b
    for b in BAD], ids=lambda b: b.id)
def test_bad_input_is_exactly_one_line_naming_key_value_and_what_is_allowed(bad_runs, bad):
    _, result = bad_runs[bad.id]
    lines = output_lines(result)
    assert len(lines) == 1, "\n".join(lines)
    line = lines[0]
    assert line.startswith("kt-run: error: ") and bad.key in line and bad.value in line, line
    assert re.search(bad.allowed, line), line
    for name in bad.valid:
        assert name in line, line


def test_hydra_full_error_shows_the_traceback(real_bad_runs):
    cwd, result = real_bad_runs["full error"]
    assert result.returncode != 0
    assert "Traceback" in result.stderr
    assert "ConfigError: schedule.duration=-5.0 is not allowed" in result.stderr
    assert not list(cwd.rglob(RESULTS_NAME))


# ----------------------------------------------------------------------------- determinism
@pytest.fixture(scope="module")
def good_runs(kt_run, tmp_path_factory):
    jobs = {
        "seed0": (tmp_path_factory.mktemp("seed0"), (*SMALL, "seed=0"), None),
        "seed0 again": (tmp_path_factory.mktemp("seed0again"), (*SMALL, "seed=0"), None),
        "seed1": (tmp_path_factory.mktemp("seed1"), (*SMALL, "seed=1"), None),
    }
    results = run_concurrently(kt_run, jobs, fresh=["seed0 again"])
    for name, result in results.items():
        assert result.returncode == 0, f"{name}: {result.stderr}"
    return {name: (jobs[name][0] / "run", result) for name, result in results.items()}


@pytest.fixture(scope="module")
def reruns(good_runs, tmp_path_factory):
    """After good_runs: second runs into an occupied directory, into a directory holding a
    results.csv of unknown origin, and a run whose threshold keeps nothing (one DRIVER process)."""
    seed0 = good_runs["seed0"][0]
    orphan = tmp_path_factory.mktemp("orphan")
    (orphan / "run").mkdir()
    (orphan / "run" / RESULTS_NAME).write_bytes(FOREIGN)
    # Every file but the job log, which later jobs append to: results and Hydra's record (.hydra).
    before = {p: p.read_bytes() for p in seed0.rglob("*") if p.is_file() and p.suffix != ".log"}
    assert seed0 / RESULTS_NAME in before and seed0 / ".hydra" / "overrides.yaml" in before
    names = ["same config", "other config", "orphan", "keeps nothing"]
    cases = [(seed0.parent, (*SMALL, "seed=0")), (seed0.parent, (*SMALL, "seed=1")),
             (orphan, SMALL), (tmp_path_factory.mktemp("thr"), (*SMALL, "transfer.threshold=1e-9"))]
    results = dict(zip(names, run_driver(cases)))
    return seed0, before, dict(zip(names, (cwd / "run" for cwd, _ in cases))), results


def test_a_run_from_another_directory_writes_only_its_run_directory(good_runs):
    run_dir, result = good_runs["seed0"]
    assert sorted(p.name for p in run_dir.parent.iterdir()) == ["run"]
    assert (run_dir / RESULTS_NAME).is_file() and (run_dir / META_NAME).is_file()
    assert f"results: {run_dir / RESULTS_NAME}" in result.stdout
    recorded = json.loads((run_dir / META_NAME).read_text())["settings"]  # kt-plot tells configs apart by it
    assert recorded["transfer.method"] == "lpa" and recorded["schedule.duration"] == 60
    assert "Traceback" not in result.stdout + result.stderr


def test_the_same_seed_gives_byte_identical_results(good_runs):
    first = (good_runs["seed0"][0] / RESULTS_NAME).read_bytes()
    assert (good_runs["seed0 again"][0] / RESULTS_NAME).read_bytes() == first
    assert first.count(b"\n") == 4  # header + evaluations at 0, 30 and 60 s


def test_a_forked_run_prints_and_writes_what_a_fresh_console_script_does(good_runs):
    """The tests' forked kt-run (tests/forked_run.py) against the console script started anew:
    the same results, record and output lines but for the run folder and the wall time."""
    (forked_dir, forked), (fresh_dir, fresh) = good_runs["seed0"], good_runs["seed0 again"]
    assert forked.returncode == fresh.returncode == 0

    def lines(result, run_dir):
        text = (result.stdout + "\n--\n" + result.stderr).replace(str(run_dir), "RUN")
        return [re.sub(r"^\[[^]]*\]|\d+\.\d+ s wall", "", line) for line in text.splitlines()]

    assert lines(forked, forked_dir) == lines(fresh, fresh_dir)
    assert "results: RUN/results.csv" in lines(forked, forked_dir)
    record = [json.loads((d / META_NAME).read_text()) for d in (forked_dir, fresh_dir)]
    for entry in record:
        entry.pop("wall_seconds", None)
    assert record[0] == record[1]


def test_different_seeds_give_different_results(good_runs):
    a = (good_runs["seed0"][0] / RESULTS_NAME).read_text().splitlines()
    b = (good_runs["seed1"][0] / RESULTS_NAME).read_text().splitlines()
    assert a[0] == b[0] and a[1:] != b[1:]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_in_process_after_another_seed_equals_kt_run_alone(good_runs, compose, tmp_path):
    """seed 1 then seed 0 in one process == seed 0 alone in a fresh kt-run: no leaked state."""
    from kt.cli import run_job

    assert run_job(compose(*SMALL, "seed=1"), tmp_path / "one") is not None
    assert run_job(compose(*SMALL, "seed=0"), tmp_path / "zero") is not None
    expected = good_runs["seed0"][0]
    assert (tmp_path / "zero" / RESULTS_NAME).read_bytes() == (expected / RESULTS_NAME).read_bytes()
    recorded = json.loads((expected / META_NAME).read_text())["config_hash"]
    assert json.loads((tmp_path / "zero" / META_NAME).read_text())["config_hash"] == recorded


def _race_into(folder, run_a, run_b, monkeypatch):
    """Run A's job; once A is inside its critical section (checked, about to write), run B's
    whole job into the same folder and let B reach the folder lock before A writes. Returns what
    B's run_job returned or raised."""
    import contextlib
    import threading

    import kt.cli

    real_save, real_lock, outcome = kt.cli._save_record, kt.cli._folder_lock, {}
    b_at_lock = threading.Event()

    def b():
        try:
            outcome["b"] = run_b()
        except BaseException as error:  # refused: OutputExists, or SystemExit outside a sweep
            outcome["b"] = error

    @contextlib.contextmanager
    def spied_lock(output_dir):
        if threading.current_thread() is outcome.get("thread"):
            b_at_lock.set()  # B has run its job and is about to check and write
        with real_lock(output_dir):
            yield

    def save_then_race(cfg, output_dir):
        if "thread" not in outcome and output_dir == folder:  # A: B runs a whole job now
            outcome["thread"] = threading.Thread(target=b)
            outcome["thread"].start()
            assert b_at_lock.wait(timeout=120)
            outcome["thread"].join(timeout=1)  # unlocked, B's writes take milliseconds
        real_save(cfg, output_dir)

    monkeypatch.setattr(kt.cli, "_save_record", save_then_race)
    monkeypatch.setattr(kt.cli, "_folder_lock", spied_lock)
    assert run_a() is not None
    outcome["thread"].join()
    return outcome["b"]


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_two_runs_finishing_at_once_in_one_folder_lose_nothing(compose, tmp_path, monkeypatch):
    """Two kt-runs started in the same second share a run folder. Run A has passed its check that
    no one wrote results meanwhile; run B, a whole job of another seed, finishes in the folder
    before A writes. B must wait for A's writes and then be refused: unlocked, both exited 0 and
    one run's results were lost (or the CSV of one beside the record of the other)."""
    import kt.cli
    from kt.results import read_results

    folder = tmp_path / "run"
    b = _race_into(folder, lambda: kt.cli.run_job(compose(*SMALL, "seed=0"), folder),
                   lambda: kt.cli.run_job(compose(*SMALL, "seed=1"), folder), monkeypatch)
    assert isinstance(b, (kt.cli.OutputExists, SystemExit)), b
    assert set(read_results(folder / RESULTS_NAME)["seed"]) == {0}
    assert json.loads((folder / META_NAME).read_text())["seed"] == 0


def test_a_twin_copy_and_a_run_finishing_at_once_in_one_folder_lose_nothing(compose, tmp_path, monkeypatch):
    """The same race where A copies a finished twin's rows (a sweep's identical scratch job)."""
    import kt.cli
    from kt.results import read_results

    monkeypatch.setattr(kt.cli, "_in_sweep", lambda: True)
    scratch = ("transfer=none", "schedule.duration=60", "schedule.eval_every=30")
    assert kt.cli.run_job(compose(*scratch, "schedule.transfer_at=30"), tmp_path / "twin") is not None
    folder = tmp_path / "copy"
    b = _race_into(folder, lambda: kt.cli.run_job(compose(*scratch, "schedule.transfer_at=45"), folder),
                   lambda: kt.cli.run_job(compose(*scratch, "schedule.transfer_at=45", "seed=1"), folder),
                   monkeypatch)
    assert isinstance(b, kt.cli.OutputExists), b
    assert json.loads((folder / META_NAME).read_text())["copied_from"] == "twin"
    assert set(read_results(folder / RESULTS_NAME)["seed"]) == {0}


def test_a_threshold_that_keeps_nothing_completes(reruns):
    import csv

    _, _, run_dirs, results = reruns
    assert results["keeps nothing"].returncode == 0, results["keeps nothing"].stderr
    rows = list(csv.DictReader(open(run_dirs["keeps nothing"] / RESULTS_NAME)))
    assert [r["time"] for r in rows] == ["0.0", "30.0", "60.0"]
    assert [r["n_transferred"] for r in rows] == ["0", "0", "0"]
    assert [r["reuse_fraction"] for r in rows] == ["", "0.0", "0.0"]
    assert all(r["mean_error"] not in ("", "nan") for r in rows)


# ----------------------------------------------------------------------------- output safety
def test_rerunning_the_same_config_skips_and_keeps_the_results(reruns):
    seed0, before, _, results = reruns
    result = results["same config"]
    assert result.returncode == 0, result.stderr
    assert "already complete, skipped" in result.stdout + result.stderr
    assert {p: p.read_bytes() for p in before} == before


def test_another_config_refuses_to_overwrite_the_results(reruns):
    seed0, before, _, results = reruns
    result = results["other config"]
    lines = output_lines(result)
    assert result.returncode != 0 and "Traceback" not in result.stdout + result.stderr
    assert len(lines) == 1 and lines[0].startswith("kt-run: error: "), lines
    assert str(seed0 / RESULTS_NAME) in lines[0] and "refusing to overwrite" in lines[0]
    assert {p: p.read_bytes() for p in before} == before


def test_a_cut_short_results_file_of_the_same_config_is_run_again(tmp_path, compose):
    from kt.cli import run_job

    run_dir = tmp_path / "run"
    assert run_job(compose(*SMALL), run_dir) is not None
    whole = (run_dir / RESULTS_NAME).read_bytes()
    # a row short; a row cut in the middle; cut inside its last field; a value edited by hand
    edited = whole.replace(b"0.0,", b"0.5,", 1)
    for cut in (whole[:whole.rindex(b"\n", 0, len(whole) - 1) + 1], whole[:len(whole) - 20], whole[:-4], edited):
        assert cut != whole
        (run_dir / RESULTS_NAME).write_bytes(cut)
        assert run_job(compose(*SMALL), run_dir) is not None, "taken for complete"
        assert (run_dir / RESULTS_NAME).read_bytes() == whole
        kept = list(run_dir.glob(f"{RESULTS_NAME}.kept-*"))  # nothing lost: the damaged file beside
        assert [p.read_bytes() for p in kept] == [cut]
        kept[0].unlink()
    assert run_job(compose(*SMALL), run_dir) is None  # whole again: skipped


def test_results_record_the_kt_code_that_wrote_them_and_a_skip_names_other_code(tmp_path, compose, caplog):
    """After a git pull that changes kt, a rerun skipped every job as complete, silently."""
    import json
    import logging

    from kt.numba_cache import sources_digest

    run_dir = tmp_path / "run"
    assert run_job_of(compose, run_dir) is not None
    record = json.loads((run_dir / "results.json").read_text())
    assert record["kt"]["sources"] == sources_digest()[:16] and record["kt"]["version"]
    with caplog.at_level(logging.INFO, logger="kt"):
        assert run_job_of(compose, run_dir) is None
    assert "already complete, skipped" in caplog.text and "other kt code" not in caplog.text
    record["kt"]["sources"] = "0" * 16
    (run_dir / "results.json").write_text(json.dumps(record))
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="kt"):
        assert run_job_of(compose, run_dir) is None  # still skipped: the config is the same
    assert (f"(written by other kt code, sources {'0' * 16}, this kt's {sources_digest()[:16]}: a new "
            "hydra.run.dir runs it with this code)") in caplog.text  # a single run's folder setting


def test_a_skip_names_an_edited_class_of_ones_own(tmp_path, compose, caplog, monkeypatch):
    """Editing one's model class changes no config: a rerun skipped its jobs with no word (a
    researcher's probe). results.json records a digest of the class's module, and the skip line
    names the class whose module changed."""
    import json
    import logging
    import shutil

    shutil.copy(Path(__file__).parent / "models_of_our_own.py", tmp_path / "editable_models.py")
    monkeypatch.syspath_prepend(str(tmp_path))
    overrides = (*SMALL, "explorer.model_class=editable_models.Affine")
    run_dir = tmp_path / "run"
    from kt.cli import run_job

    assert run_job(compose(*overrides), run_dir) is not None
    record = json.loads((run_dir / "results.json").read_text())
    assert list(record["kt"]["classes"]) == ["editable_models.Affine"]
    with caplog.at_level(logging.INFO, logger="kt"):
        assert run_job(compose(*overrides), run_dir) is None
    assert "already complete, skipped" in caplog.text and "other code" not in caplog.text
    with open(tmp_path / "editable_models.py", "a") as module:
        module.write("\n# an edit\n")
    from kt.plugins import module_digest

    with caplog.at_level(logging.INFO, logger="kt"):  # this process still runs the code it imported
        assert run_job(compose(*overrides), run_dir) is None
    assert "other code" not in caplog.text
    module_digest.cache_clear()  # as in a new process, which imports the edited module
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="kt"):
        assert run_job(compose(*overrides), run_dir) is None  # still skipped: the config is the same
    assert "(written by other code of editable_models.Affine: its module changed since" in caplog.text


def run_job_of(compose, run_dir):
    from kt.cli import run_job

    return run_job(compose(*SMALL), run_dir)


def test_results_of_unknown_origin_are_never_overwritten(reruns):
    _, _, run_dirs, results = reruns
    kept = [p for p in run_dirs["orphan"].rglob("*") if p.is_file() and p.read_bytes() == FOREIGN]
    assert kept, (f"the foreign results.csv is gone (exit {results['orphan'].returncode}): "
                  f"{results['orphan'].stderr}")
    lines = output_lines(results["orphan"])
    assert results["orphan"].returncode == 2 and len(lines) == 1, lines
    assert "was not written by kt-run" in lines[0] and "refusing to overwrite" in lines[0]
    # A refused run writes nothing there, not even its (empty) log.
    assert sorted(p.name for p in run_dirs["orphan"].iterdir()) == ["results.csv"]


def test_a_refused_run_leaves_another_runs_log_whole(kt_run, tmp_path):
    """A run refused over another run's results removed that run's kt-run.log whenever kt could
    not see the folder's state before the run (a hydra.run.dir with ${...}), and appended its own
    lines to a log it could see."""
    for run_dir in (f"hydra.run.dir={tmp_path}/a${{oc.env:KT_TEST_DIR,x}}", f"hydra.run.dir={tmp_path}/b"):
        done = kt_run(tmp_path, "transfer=none", *SMALL[:2], run_dir, env={"KT_TEST_DIR": "y"})
        assert done.returncode == 0, done.stderr
        folder = tmp_path / ("ay" if "oc.env" in run_dir else "b")
        log = (folder / "kt-run.log").read_bytes()
        assert log
        for refused in (("schedule.duration=90",), ("transfer.weight=1e200",)):  # another config, a bad value
            done = kt_run(tmp_path, "transfer=none", *SMALL[1:2], *refused, run_dir, env={"KT_TEST_DIR": "y"})
            assert done.returncode == 2, done.stdout + done.stderr
            assert (folder / "kt-run.log").read_bytes() == log, refused


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_a_run_that_finishes_meanwhile_is_not_overwritten(tmp_path, compose, monkeypatch):
    import kt.experiment
    from kt import cli

    real_run = kt.experiment.run
    shared = tmp_path / "shared"
    outcome = {}

    def run_job_quietly(name, overrides):
        try:
            outcome[name] = cli.run_job(compose(*SMALL, *overrides), shared)
        except (SystemExit, Exception) as error:  # refused: the wanted behaviour for one of them
            outcome[name] = error

    def another_job_finishes_meanwhile(settings, progress=None):
        if "seed=1" not in outcome:
            outcome["seed=1"] = None
            run_job_quietly("seed=1", ("seed=1",))
        return real_run(settings, progress)

    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    monkeypatch.setattr(kt.experiment, "run", another_job_finishes_meanwhile)
    run_job_quietly("seed=0", ("seed=0",))
    written = [name for name, result in outcome.items() if isinstance(result, Path)]
    assert len(written) == 1, f"both jobs reported writing {shared}: {outcome}"
    seeds = {line.split(",")[5] for line in (shared / RESULTS_NAME).read_text().splitlines()[1:]}
    assert seeds == {written[0].split("=")[1]}


def test_write_results_is_atomic_and_leaves_no_temporary_files(tmp_path, monkeypatch):
    import kt.results

    write_results(tmp_path, [], config_hash="x")
    assert sorted(p.name for p in tmp_path.iterdir()) == [RESULTS_NAME, META_NAME]
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def fail(*_):
        raise OSError(28, "No space left on device")

    # a write that fails before its rename: the old results stay whole, no temporary file is left
    monkeypatch.setattr(kt.results.os, "replace", fail)
    with pytest.raises(OSError):
        write_results(tmp_path, [], config_hash="y")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_run_dir_that_cannot_be_made_fails_in_one_line(kt_run, tmp_path):
    from kt import cli

    (tmp_path / "afile").write_text("")
    result = kt_run(tmp_path, f"hydra.run.dir={tmp_path / 'afile' / 'run'}")
    lines = output_lines(result)
    assert result.returncode == 2 and len(lines) == 1, lines
    assert lines[0].startswith("kt-run: error: hydra.run.dir=") and "Not a directory" in lines[0]
    # the check makes and removes the folders it needs: nothing is left of a directory it made
    assert cli._check_output_dir([f"hydra.sweep.dir={tmp_path / 'new' / 'deep'}"]) is None
    assert not (tmp_path / "new").exists()


def test_a_launcher_whose_plugin_is_missing_fails_in_one_line(kt_run, tmp_path, monkeypatch):
    """hydra/launcher=ray without hydra-ray-launcher: kt's sentence and the pip command, not
    Hydra's traceback; the check itself finds a missing plugin and passes an installed one."""
    import importlib
    import importlib.util

    from kt import cli

    real = importlib.import_module

    def without_ray(name, *args, **kwargs):
        if name.startswith("hydra_plugins.hydra_ray_launcher"):
            raise ModuleNotFoundError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(importlib, "import_module", without_ray)
    message = cli._check_launcher(["-m", "hydra/launcher=ray"])
    assert message and message.startswith("hydra/launcher=ray needs its Hydra plugin") \
        and 'pip install "kt[ray]"' in message
    monkeypatch.setattr(importlib, "import_module", real)
    assert cli._check_launcher(["hydra/launcher=joblib"]) is None
    # Off a cluster submitit's SLURM executor raised 'Could not detect "srun"' as a traceback.
    monkeypatch.setattr("shutil.which", lambda name: None)
    assert cli._check_launcher(["-m", "hydra/launcher=submitit_slurm"]).startswith(
        "hydra/launcher=submitit_slurm submits the sweep to SLURM, and this machine has no srun")
    for args in (["hydra/launcher=submitit_slurm"], ["-m", "--help", "hydra/launcher=submitit_slurm"],
                 ["--cfg", "job", "hydra/launcher=submitit_slurm"]):
        assert cli._check_launcher(args) is None, args  # no sweep is submitted
    for args in (["-m", "--cfg", "job"], ["-m", "--cfg=job"], ["-m", "-cjob"], ["--multirun", "-i"]):
        # Hydra: "ValueError: Only one of --run, --multirun, --cfg, --info ..." as a traceback
        assert " together are not allowed: Hydra runs one of -m, --cfg, --info" in cli._check_modes(args), args
    # A mistyped launcher or a sweeper whose plugin is not installed: Hydra's multi-line dump.
    assert cli._check_launcher(["-m", "hydra/launcher=jobilb"]) == (
        "hydra/launcher='jobilb' is not allowed: valid launchers here: basic, joblib, ray, submitit_local, "
        "submitit_slurm (another needs its Hydra plugin installed)")
    assert cli._check_launcher(["-m", "hydra/sweeper=optuna"]).startswith(
        "hydra/sweeper='optuna' is not allowed: valid sweepers here: basic")
    assert cli._check_launcher(["hydra.searchpath=[file:///elsewhere]", "hydra/launcher=mine"]) is None
    monkeypatch.setattr("shutil.which", lambda name: f"/usr/bin/{name}")
    assert cli._check_launcher(["-m", "hydra/launcher=submitit_slurm"]) is None
    if importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None:
        result = kt_run(tmp_path, "-m", "seed=0,1", "hydra/launcher=ray",
                        f"hydra.sweep.dir={tmp_path / 'sweep'}")
        lines = output_lines(result)
        assert result.returncode == 2 and len(lines) == 1, lines
        assert lines[0] == f"kt-run: error: {message}"
        assert not (tmp_path / "sweep").exists()


@pytest.mark.parametrize("value, where", [("0", "env"), ("abc", "env"), ("²", "env"), ("20000", "env"),
                                          ("0", "hydra.job.env_set")])
def test_a_thread_count_that_cannot_be_used_fails_in_one_line_before_the_run(kt_run, tmp_path, value, where):
    """KT_THREADS=0 passed a two-link run unseen and stopped a three-link run mid-way with a
    traceback: it is read only by evaluations of thousands of test points. Set for the job by
    Hydra (hydra.job.env_set), it passed kt-run's start and raised from run()."""
    given = dict(env={"KT_THREADS": value}) if where == "env" else {}
    extra = () if where == "env" else (f"+hydra.job.env_set.KT_THREADS={value}",)
    result = kt_run(tmp_path, *SMALL, *extra, f"hydra.run.dir={tmp_path / 'run'}", **given)
    lines = output_lines(result)
    assert result.returncode == 2 and lines == [f"kt-run: error: KT_THREADS={value!r} is not allowed: "
                                                "give a whole number of threads from 1 to 256"], lines
    assert not (tmp_path / "run").exists()


def test_help_runs_whatever_the_thread_count(kt_run, tmp_path):
    result = kt_run(tmp_path, "--help", env={"KT_THREADS": "0"})
    assert result.returncode == 0 and "kt-run" in result.stdout, result.stdout + result.stderr


def test_run_in_python_refuses_a_thread_count_that_cannot_be_used(monkeypatch):
    from kt.config import ConfigError, Settings
    from kt.experiment import run

    monkeypatch.setenv("KT_THREADS", "0")
    with pytest.raises(ConfigError, match="KT_THREADS='0' is not allowed"):
        run(Settings())


def test_a_job_count_joblib_cannot_use_fails_in_one_line_before_the_sweep_dir_is_made(kt_run, tmp_path,
                                                                                      monkeypatch):
    """KT_JOBS=0 or hydra.launcher.n_jobs=abc gave a 36-line traceback and left a sweep folder."""
    from kt import cli

    joblib = ["-m", "seed=0,1", "hydra/launcher=joblib"]
    monkeypatch.delenv("KT_JOBS", raising=False)
    assert cli._check_jobs(joblib) is None and cli._check_jobs([*joblib, "hydra.launcher.n_jobs=-1"]) is None
    assert cli._check_jobs([*joblib, "hydra.launcher.n_jobs=abc"]).startswith(
        "hydra.launcher.n_jobs='abc' is not allowed: it must be how many jobs")
    assert cli._check_jobs(["-m", "seed=0,1", "hydra.launcher.n_jobs=2"]).startswith(  # basic launcher
        "hydra.launcher.n_jobs=2 is not allowed without hydra/launcher=joblib")
    monkeypatch.setenv("KT_JOBS", "2")
    assert cli._check_jobs(joblib) is None
    monkeypatch.setenv("KT_JOBS", "1000")  # hung a two-job sweep starting a thousand workers
    cores = cli._usable_cores()
    assert cli._check_jobs(joblib) == (
        f"KT_JOBS='1000' is not allowed: it must be how many jobs the joblib launcher runs at once, an "
        f"integer from 1 to {4 * cores} (4 per core), or from -1 (one per core) to -{cores} (joblib's "
        "count of all cores but |n| - 1)")
    monkeypatch.setenv("KT_JOBS", str(-cores - 1))  # joblib: no worker at all
    assert cli._check_jobs(joblib).startswith(f"KT_JOBS='{-cores - 1}' is not allowed")
    monkeypatch.setenv("KT_JOBS", "abc")
    assert cli._check_jobs(["-m", "seed=0,1"]) is None  # only the joblib launcher reads it
    assert cli._check_jobs([*joblib, "hydra.launcher.n_jobs=2"]) is None  # the override wins
    assert cli._check_jobs([*joblib, "++hydra.launcher.n_jobs=0"]).startswith("hydra.launcher.n_jobs='0'")
    result = kt_run(tmp_path, *joblib, f"hydra.sweep.dir={tmp_path / 'sweep'}", env={"KT_JOBS": "0"})
    lines = output_lines(result)
    assert result.returncode == 2 and len(lines) == 1, lines
    assert lines[0].startswith("kt-run: error: KT_JOBS='0' is not allowed")
    assert not (tmp_path / "sweep").exists()


def test_a_copied_results_csv_taken_for_an_interrupted_write_is_kept_not_overwritten(tmp_path):
    """A results.csv without results.json whose label, seed and length match is run again as an
    interrupted write; when the new rows differ it was another configuration's: kept aside."""
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
    (uniform,) = run_driver([(tmp_path / "a", (*SMALL, "transfer.source_data=uniform"))])
    assert uniform.returncode == 0, uniform.stderr
    copied = (tmp_path / "a" / "run" / RESULTS_NAME).read_bytes()
    (tmp_path / "b" / "run").mkdir()
    (tmp_path / "b" / "run" / RESULTS_NAME).write_bytes(copied)  # no results.json beside it
    (default,) = run_driver([(tmp_path / "b", SMALL)])
    assert default.returncode == 0, default.stderr
    kept = list((tmp_path / "b" / "run").glob(f"{RESULTS_NAME}.kept-*"))
    assert len(kept) == 1 and kept[0].read_bytes() == copied
    assert (tmp_path / "b" / "run" / RESULTS_NAME).read_bytes() != copied
    assert "was not this job's interrupted write: kept as" in default.stdout + default.stderr


def test_an_older_kts_interrupted_write_is_run_again_and_not_kept_as_other_rows(tmp_path):
    """An older kt wrote no *_before_transfer columns: its interrupted write of this very job (no
    results.json) holds the same rows in its columns. It was kept aside as "other rows", with a
    warning that it was not this job's (a diff review)."""
    from kt.results import ADDED_COLUMNS

    (done,) = run_driver([(tmp_path, SMALL)])
    assert done.returncode == 0, done.stderr
    results = tmp_path / "run" / RESULTS_NAME
    new = results.read_text()
    older = "".join(",".join(line.split(",")[:-len(ADDED_COLUMNS)]) + "\n" for line in new.splitlines())
    results.write_text(older)
    (tmp_path / "run" / META_NAME).unlink()
    (again,) = run_driver([(tmp_path, SMALL)])
    assert again.returncode == 0, again.stderr
    said = again.stdout + again.stderr
    assert "has no readable results.json (an interrupted write); running again" in said
    assert "kept as" not in said and not list((tmp_path / "run").glob(f"{RESULTS_NAME}.kept-*"))
    assert results.read_text() == new
    (tmp_path / "run" / META_NAME).unlink()  # this kt's own interrupted write: the same, kept not
    (own,) = run_driver([(tmp_path, SMALL)])
    assert own.returncode == 0 and "running again" in own.stdout + own.stderr
    assert not list((tmp_path / "run").glob(f"{RESULTS_NAME}.kept-*")) and results.read_text() == new


def test_an_edited_copy_of_a_packaged_config_in_a_config_dir_is_refused_a_plain_copy_runs(tmp_path):
    """myconf/robot/two_link.yaml with longer links ran the packaged arms without a word (Hydra
    reads kt's file of that name first), though kt checked the copy's keys (a probe)."""
    from importlib.resources import files

    packaged = (files("kt.conf") / "robot" / "two_link.yaml").read_text()
    for name, text in (("edited", packaged.replace("[0.7, 0.4]", "[0.9, 0.9]")), ("copy", packaged)):
        (tmp_path / name / "robot").mkdir(parents=True)
        (tmp_path / name / "robot" / "two_link.yaml").write_text(text)
    assert packaged.count("[0.7, 0.4]") == 1
    (tmp_path / "top").mkdir()
    (tmp_path / "top" / "config.yaml").write_text((files("kt.conf") / "config.yaml").read_text() + "\n# mine\n")
    edited, copy, top = run_driver([(tmp_path, ("--config-dir", str(tmp_path / name), *SMALL))
                                    for name in ("edited", "copy", "top")])
    assert edited.returncode == 2 and output_lines(edited) == [
        f"kt-run: error: {tmp_path / 'edited' / 'robot' / 'two_link.yaml'} has the name of kt's packaged "
        "robot/two_link.yaml, which Hydra reads in its place (robot=two_link is kt's), so yours is never "
        "used; give it a name of its own (robot/two_link_mine.yaml, chosen with robot=two_link_mine)"]
    assert top.returncode == 2 and "config.yaml has the name of kt's own config.yaml" in output_lines(top)[0]
    assert copy.returncode == 0, copy.stderr
    record = json.loads((tmp_path / "run" / META_NAME).read_text())
    assert record["settings"]["robot.target.lengths"] == [0.7, 0.4]


def test_a_shadowing_file_the_command_does_not_choose_does_not_mask_the_real_mistake(tmp_path):
    """robot/two_link.yaml of one's own refused robot=typo too, hiding typo.yaml's misspelt key."""
    from importlib.resources import files

    from kt.cli import _check_config_files

    packaged = (files("kt.conf") / "robot" / "two_link.yaml").read_text()
    (tmp_path / "robot").mkdir()
    (tmp_path / "robot" / "two_link.yaml").write_text(packaged.replace("[0.7, 0.4]", "[0.9, 0.9]"))
    (tmp_path / "robot" / "typo.yaml").write_text(packaged.replace("name: two_link", "name: typo")
                                                  .replace("  lengths: [0.7", "  lenghts: [0.7"))
    given = ["--config-dir", str(tmp_path)]
    assert "robot.target.lenghts is not a config key" in _check_config_files([*given, "robot=typo"])
    assert "has the name of kt's packaged robot/two_link.yaml" in _check_config_files(given)
    assert "has the name of kt's packaged" in _check_config_files([*given, "-m", "robot=three_link,two_link"])
    (tmp_path / "robot" / "typo.yaml").write_text(packaged.replace("name: two_link", "name: typo"))
    assert _check_config_files([*given, "robot=typo"]) is None
    # An edited copy of a packaged launcher is never used either, where the command chooses it.
    (tmp_path / "hydra" / "launcher").mkdir(parents=True)
    (tmp_path / "hydra" / "launcher" / "joblib.yaml").write_text(
        (files("kt.conf") / "hydra" / "launcher" / "joblib.yaml").read_text() + "verbose: 10\n")
    assert "has the name of kt's packaged hydra/launcher/joblib.yaml" in _check_config_files(
        [*given, "robot=typo", "-m", "hydra/launcher=joblib"])
    assert _check_config_files([*given, "robot=typo", "-m", "seed=0,1"]) is None


def test_a_config_dir_of_ones_own_keeps_the_one_line_checks(tmp_path):
    """--config-dir switched the command-line checks off: a misspelled key ran (recorded in
    overrides.yaml, never read), a wrong type or group option got Hydra's dump. Its folder's
    options are valid choices beside the packaged ones."""
    robots = tmp_path / "myconf" / "robot"
    robots.mkdir(parents=True)
    (robots / "wide2.yaml").write_text(
        "name: wide2\nsource:\n  lengths: [0.5, 0.5]\n  joint_limits: [[-1.5, 0.0], [0.4, 2.9]]\n"
        "target:\n  lengths: [0.8, 0.4]\n  joint_limits: [[-1.5, 0.0], [0.4, 2.9]]\n")
    folder = str(tmp_path / "myconf")
    cases = [(tmp_path / name, args) for name, args in (
        ("typo", ("--config-dir", folder, "robot=wide2", "+transfer.treshold=0.01")),
        ("type", (f"--config-dir={folder}", "explorer.k=abc")),
        ("option", ("-cd", folder, "robot=wide3")),
        ("good", ("--config-dir", folder, "robot=wide2", *SMALL)))]
    (robots / "half.yaml").write_text(
        "name: half\ntarget:\n  lengths: [0.8, 0.4]\n  joint_limits: [[-1.5, 0.0], [0.4, 2.9]]\n")
    cases.append((tmp_path / "half", ("--config-dir", folder, "robot=half", *SMALL)))
    # A file composed from another (a defaults list) has the sections it inherits.
    (robots / "inherit.yaml").write_text("defaults:\n  - two_link\n\nname: inherit\n")
    cases.append((tmp_path / "inherit", ("--config-dir", folder, "robot=inherit", *SMALL)))
    for cwd, _ in cases:
        cwd.mkdir()
    typo, wrong_type, option, good, half, inherit = run_driver(cases)
    assert inherit.returncode == 0, inherit.stdout + inherit.stderr
    # A robot file without source: ran with the schema's default source arms, silently.
    assert half.returncode == 2 and output_lines(half) == [
        f"kt-run: error: robot=half is not allowed: {robots / 'half.yaml'} gives no source: lengths "
        "and joint_limits (a robot file gives source: and target:, each with lengths: and "
        "joint_limits:, as conf/robot/two_link.yaml does)"], output_lines(half)
    assert not (tmp_path / "half" / "run").exists()
    for result, expected in ((typo, "kt-run: error: transfer.treshold is not a config key"),
                             (wrong_type, "kt-run: error: explorer.k='abc' is not allowed"),
                             (option, "kt-run: error: robot='wide3' is not allowed: valid robot "
                                      "configs: half, inherit, three_link, two_link, wide2")):
        lines = output_lines(result)
        assert result.returncode == 2 and len(lines) == 1 and lines[0].startswith(expected), lines
    assert good.returncode == 0, good.stdout + good.stderr
    assert (tmp_path / "good" / "run" / RESULTS_NAME).is_file()


def test_a_robot_without_its_own_schedule_is_warned_of(tmp_path):
    """robot=three_link alone ran the two-link schedule (transfer at 180 s, not 900 s), silently."""
    cases = [(tmp_path / name, args) for name, args in (
        ("alone", ("robot=three_link", "transfer=none")),
        ("named", ("robot=three_link", "schedule=two_link", "transfer=none", "schedule.eval_every=30")),
        ("own", ("robot=three_link", "schedule=three_link", *SMALL)),
        ("keys", ("robot=three_link", *SMALL)),  # every schedule key set by hand: a choice too
        ("scratch", ("robot=three_link", "transfer=none", "schedule.duration=60", "schedule.eval_every=30")),
        ("some", ("robot=three_link", "++schedule.duration=240", "schedule.eval_every=120")),
        ("mine", ("--config-dir", str(tmp_path / "conf"), "robot=myarm", "transfer=none")))]
    for group, text in (("robot", (Path(__file__).parents[1] / "conf" / "robot" / "two_link.yaml")
                         .read_text().replace("name: two_link", "name: myarm")),
                        ("schedule", "duration: 300.0\neval_every: 60.0\ntransfer_at: 120.0\n")):
        (tmp_path / "conf" / group).mkdir(parents=True)
        (tmp_path / "conf" / group / "myarm.yaml").write_text(text)
    for cwd, _ in cases:
        cwd.mkdir()
    alone, *chosen, some, mine = run_driver(cases)
    # An arm and a schedule of one's own in a --config-dir: the schedule of its name is looked up there.
    assert mine.returncode == 0 and ("robot=myarm runs schedule=two_link (the default); its own is "
                                     "schedule=myarm") in mine.stdout + mine.stderr
    warning = ("robot=three_link runs schedule=two_link (the default); its own is schedule=three_link "
               "(name schedule=two_link to keep this one without this warning)")
    assert alone.returncode == 0 and some.returncode == 0 and all(r.returncode == 0 for r in chosen)
    assert warning in alone.stdout + alone.stderr
    # Some keys set: the others still come from the two-link schedule (the transfer at 180 s, not 900 s).
    assert ("robot=three_link runs schedule=two_link (the default) for schedule.transfer_at=180; its own "
            "is schedule=three_link (name schedule=two_link, or set schedule.transfer_at, to keep this one "
            "without this warning)") in some.stdout + some.stderr
    assert not any("its own is schedule" in r.stdout + r.stderr for r in chosen)


def test_a_broken_file_in_a_config_dir_is_one_sentence(tmp_path):
    """A YAML syntax error in one's own robot file was a yaml traceback of 40 lines, a misspelled
    key (``lenghts:``) Hydra's six-line dump."""
    cases = []
    for name, text in (("syntax", "name: s\nsource:\n  lengths: [0.5, 0.5\n  joint_limits: [[0, 1], [0, 1]]\n"),
                       ("key", "name: k\nsource:\n  lengths: [0.5, 0.5]\n  joint_limits: [[0, 1], [0, 1]]\n"
                               "target:\n  lenghts: [0.7, 0.4]\n  joint_limits: [[0, 1], [0, 1]]\n"),
                       ("list", "- 1\n- 2\n")):
        (tmp_path / name / "conf" / "robot").mkdir(parents=True)
        (tmp_path / name / "conf" / "robot" / "mine.yaml").write_text(text)
        cases.append((tmp_path / name, ("--config-dir", str(tmp_path / name / "conf"), "robot=mine", *SMALL)))
    syntax, key, listed = run_driver(cases)
    path = {name: tmp_path / name / "conf" / "robot" / "mine.yaml" for name in ("syntax", "key", "list")}
    assert output_lines(syntax) == [f"kt-run: error: {path['syntax']} is not valid YAML (line 4, column 15): "
                                    "expected ',' or ']', but got ':'; mend it or move it out of the config dir"]
    assert output_lines(key) == [f"kt-run: error: {path['key']}: robot.target.lenghts is not a config key: "
                                 "robot.target has lengths, joint_limits"]
    assert output_lines(listed) == [f"kt-run: error: {path['list']} is not a mapping of keys to values (it "
                                    "holds a list); mend it or move it out of the config dir"]
    for name, result in zip(path, (syntax, key, listed)):
        assert result.returncode == 2 and not (tmp_path / name / "run").exists()


def test_a_config_dir_check_reads_only_the_files_the_command_chooses(tmp_path):
    """The check above first read every file: a piece included at another package (its keys are
    the arm's, not the robot's), an editor's lock file, a draft never chosen blocked every run."""
    robots = tmp_path / "conf" / "robot"
    robots.mkdir(parents=True)
    (robots / "arm_long.yaml").write_text("lengths: [0.8, 0.5]\njoint_limits: [[-1.5, 0.0], [0.4, 2.9]]\n")
    (robots / "mine.yaml").write_text("defaults:\n  - arm_long@target\n  - _self_\nname: mine\n"
                                      "source:\n  lengths: [0.5, 0.5]\n  joint_limits: [[-1.5, 0.0], [0.4, 2.9]]\n")
    (robots / "draft.yaml").write_text("name: draft\nsource: [0.5,\n")
    (robots / ".#mine.yaml").symlink_to("user@host.1:1")
    (tmp_path / "run").mkdir()
    folder = str(tmp_path / "conf")
    done, draft = run_driver([(tmp_path / "run", ("--config-dir", folder, "robot=mine", *SMALL)),
                              (tmp_path, ("--config-dir", folder, "robot=draft", *SMALL))])
    assert done.returncode == 0, done.stdout + done.stderr
    settings = json.loads((tmp_path / "run" / "run" / "results.json").read_text())["settings"]
    assert settings["robot.target.lengths"] == [0.8, 0.5]  # the piece was composed in
    assert draft.returncode == 2 and output_lines(draft)[0].startswith(
        f"kt-run: error: {robots / 'draft.yaml'} is not valid YAML")


def test_a_transfer_map_of_ones_own_is_a_class_and_a_yaml(kt_run, tmp_path):
    """The README's recipe: a class in a module of one's own, one YAML in a --config-dir's
    transfer/ folder, and kt-run runs it under its own name, kt-plot draws it."""
    (tmp_path / "conf" / "transfer").mkdir(parents=True)
    (tmp_path / "conf" / "transfer" / "shift.yaml").write_text(
        "method: shift\nthreshold: null\nmap_class: maps_of_our_own.Shift\nmap_params:\n  scale: 0.5\n")
    env = {"PYTHONPATH": str(Path(__file__).parent)}
    done = kt_run(tmp_path, "--config-dir", str(tmp_path / "conf"), "transfer=shift", *SMALL, env=env)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "shift@30 seed 0: reaching rate" in done.stdout + done.stderr
    record = json.loads((tmp_path / "run" / META_NAME).read_text())
    assert record["settings"]["transfer.map_class"] == "maps_of_our_own.Shift"
    assert record["settings"]["transfer.map_params.scale"] == 0.5
    wrong = kt_run(tmp_path / "wrong", "--config-dir", str(tmp_path / "conf"), "transfer=shifted",
                   *SMALL, env=env)
    assert wrong.returncode == 2 and output_lines(wrong) == [
        "kt-run: error: transfer='shifted' is not allowed: valid transfer configs: lpa, none, pa, shift"]


def test_an_inverse_model_of_ones_own_is_a_class_and_a_yaml(kt_run, tmp_path):
    """The README's recipe: a class in a module of one's own, an explorer YAML on top of
    goal_babbling in a --config-dir; a class that fails in the run is one sentence, no results."""
    (tmp_path / "conf" / "explorer").mkdir(parents=True)
    (tmp_path / "conf" / "explorer" / "affine.yaml").write_text(
        "defaults:\n  - goal_babbling\n  - _self_\nmodel_class: models_of_our_own.Affine\n"
        "model_params: {ridge: 0.001}\nmodel_batch: 4\n")
    env = {"PYTHONPATH": str(Path(__file__).parent)}
    done = kt_run(tmp_path, "--config-dir", str(tmp_path / "conf"), "explorer=affine", *SMALL, env=env)
    assert done.returncode == 0, done.stdout + done.stderr
    settings = json.loads((tmp_path / "run" / META_NAME).read_text())["settings"]
    assert (settings["explorer.model_class"], settings["explorer.model_params.ridge"],
            settings["explorer.model_batch"]) == ("models_of_our_own.Affine", 0.001, 4)
    assert "explorer.k" not in settings  # kt's model's option: no effect here
    wrong = kt_run(tmp_path / "wrong", "explorer.model_class=models_of_our_own.WrongShape", *SMALL, env=env)
    assert wrong.returncode == 2 and output_lines(wrong) == [
        "kt-run: error: explorer.model_class=models_of_our_own.WrongShape: predict returned shape "
        "(1, 1) for 1 position; it must return one row of 2 joint angles per position"]
    assert not (tmp_path / "wrong" / "run" / "results.csv").exists()
    # The run's log says why too (it was left empty, the sentence on the console only).
    assert (tmp_path / "wrong" / "run" / "kt-run.log").read_text().rstrip().endswith(
        "[kt][ERROR] - " + output_lines(wrong)[0])


def test_a_refused_run_leaves_what_was_there_and_odd_labels_resume(tmp_path):
    """A bad value removed a .hydra record and a log file that were in the run folder before
    kt-run (not its own); condition=null passed the check for a preset without -m; a run labelled
    NA was read back as unlabelled, so every rerun ran it again and kt-plot skipped it."""
    (tmp_path / "a" / "run" / ".hydra").mkdir(parents=True)
    (tmp_path / "a" / "run" / ".hydra" / "config.yaml").write_text("x\n")
    (tmp_path / "a" / "run" / "kt-run.log").write_text("an earlier log\n")
    (tmp_path / "b").mkdir()
    (tmp_path / "c").mkdir()
    (tmp_path / "d" / "run").mkdir(parents=True)  # an empty folder of one's own: it stays too
    (tmp_path / "e").mkdir()
    refused, preset, first, again, empty, made = run_driver([
        (tmp_path / "a", ("seed=-1", *SMALL)),
        (tmp_path / "b", ("experiment=fig3a", "condition=null", *SMALL)),
        (tmp_path / "c", ("label=NA", *SMALL)),
        (tmp_path / "c", ("label=NA", *SMALL)),
        (tmp_path / "d", ("seed=-1", *SMALL)),
        (tmp_path / "e", ("seed=-1", *SMALL))])  # no run folder before: the one it made goes
    assert refused.returncode == 2 and empty.returncode == 2 and made.returncode == 2
    assert (tmp_path / "d" / "run").is_dir() and not any((tmp_path / "d" / "run").iterdir())
    assert (tmp_path / "e").is_dir() and not (tmp_path / "e" / "run").exists()
    assert (tmp_path / "a" / "run" / ".hydra" / "config.yaml").read_text() == "x\n"
    assert (tmp_path / "a" / "run" / "kt-run.log").read_text() == "an earlier log\n"
    assert preset.returncode == 2 and "experiment=fig3a is not allowed without -m" in output_lines(preset)[0]
    assert first.returncode == 0 and again.returncode == 0
    assert "already complete, skipped" in again.stdout + again.stderr
    assert set(load_all([tmp_path / "c"])["label"]) == {"NA"}


def test_a_preset_without_m_is_allowed_when_no_job_or_a_sweep_runs(tmp_path):
    """The refusal of experiment=NAME alone is for one job: help, the composed config and
    hydra.mode=MULTIRUN pass."""
    cases = [(tmp_path, ("--cfg", "job", "experiment=fig3a")), (tmp_path, ("--help", "experiment=fig3a"))]
    for result in run_driver(cases):
        assert result.returncode == 0, result.stdout + result.stderr
        assert "not allowed without -m" not in result.stdout + result.stderr
    assert not (tmp_path / "run").exists()


def test_a_folder_this_user_cannot_write_into_is_one_sentence(tmp_path, monkeypatch):
    """Resuming a colleague's sweep ended in a PermissionError traceback from Hydra's
    multirun.yaml: an existing folder could be 'made', so the check passed. (Tests run as root,
    who may write anywhere: os.access stands in for another user's view.)"""
    from kt import cli

    theirs = tmp_path / "theirs"
    theirs.mkdir()
    monkeypatch.setattr(cli.os, "access", lambda path, mode: Path(path) != theirs)
    assert cli._check_output_dir(["-m", f"hydra.sweep.dir={theirs}"]) == (
        f"hydra.sweep.dir={str(theirs)!r} is not allowed: this user cannot write into it ({theirs})")
    assert cli._check_output_dir(["-m", f"hydra.sweep.dir={tmp_path / 'mine'}"]) is None
    assert cli._check_output_dir([f"hydra.sweep.dir={theirs}"]) is None  # one run does not use it


def test_sweeps_the_basic_sweeper_cannot_run_and_wrong_types_in_a_config_dir_are_one_sentence(tmp_path):
    """range(0,10,0) and interval() were Hydra tracebacks, range(0) ran no job and exited 0, and a
    wrong type in a --config-dir file was Hydra's ValidationError dump with exit 1."""
    (tmp_path / "conf" / "schedule").mkdir(parents=True)
    (tmp_path / "conf" / "schedule" / "short.yaml").write_text("duration: abc\neval_every: 60\ntransfer_at: 100\n")
    cases = [(tmp_path, ("-m", "seed=range(0,10,0)")), (tmp_path, ("-m", "seed=interval(0,1)")),
             (tmp_path, ("-m", "seed=range(0)")),
             (tmp_path, ("--config-dir", str(tmp_path / "conf"), "schedule=short"))]
    (tmp_path / "conf" / "explorer").mkdir()
    (tmp_path / "conf" / "explorer" / "mine.yaml").write_text(
        "defaults: [goal_babbling, _self_]\nmodel_batch: abc\n")  # composed from another: checked too
    cases.append((tmp_path, ("--config-dir", str(tmp_path / "conf"), "explorer=mine")))
    step, interval, empty, typed, composed = run_driver(cases)
    assert composed.returncode == 2 and output_lines(composed) == [
        f"kt-run: error: {tmp_path / 'conf' / 'explorer' / 'mine.yaml'}: explorer.model_batch='abc' is not "
        "allowed: Value 'abc' of type 'str' could not be converted to Integer; mend it or move it out of "
        "the config dir"], output_lines(composed)
    for result in (step, interval, empty, typed):
        assert result.returncode == 2 and len(output_lines(result)) == 1, output_lines(result)
    assert output_lines(step) == ["kt-run: error: seed=range(0,10,0) is not allowed: range() arg 3 must not be zero"]
    assert "interval() sweeps need a sweeper that samples" in output_lines(interval)[0]
    assert output_lines(empty) == ["kt-run: error: seed=range(0) is not allowed: it sweeps over no value, "
                                   "so no job would run"]
    assert output_lines(typed)[0].startswith(
        f"kt-run: error: {tmp_path / 'conf' / 'schedule' / 'short.yaml'}: schedule.duration='abc' is not allowed")


def test_another_seeds_results_without_a_record_are_refused_not_taken_for_an_interrupted_write(tmp_path):
    """A results.csv without results.json is taken for this job's interrupted write only if it
    holds this job's label, seed and length: a copied seed-1 file in seed 0's folder passed a
    check without the seed (a mutation audit) and was run over."""
    (tmp_path / "one").mkdir()
    (done,) = run_driver([(tmp_path / "one", ("seed=1", *SMALL))])
    assert done.returncode == 0
    (tmp_path / "zero" / "run").mkdir(parents=True)
    copied = tmp_path / "zero" / "run" / RESULTS_NAME
    copied.write_bytes((tmp_path / "one" / "run" / RESULTS_NAME).read_bytes())
    before = copied.read_bytes()
    (refused,) = run_driver([(tmp_path / "zero", ("seed=0", *SMALL))])
    assert refused.returncode == 2
    assert "was not written by kt-run for this configuration" in output_lines(refused)[-1]
    assert copied.read_bytes() == before and not (tmp_path / "zero" / "run" / META_NAME).exists()


def test_a_run_folder_given_with_dot_dot_keeps_what_was_there(tmp_path):
    """Hydra's output_dir is normalised and the folder given was not, so ../d1 matched nothing
    and a refused run deleted the record and log that were in d1 before (a diff review)."""
    (tmp_path / "d1" / ".hydra").mkdir(parents=True)
    (tmp_path / "d1" / ".hydra" / "config.yaml").write_text("x\n")
    (tmp_path / "d1" / "kt-run.log").write_text("an earlier log\n")
    (tmp_path / "sub").mkdir()
    payload = json.dumps([{"cwd": str(tmp_path / "sub"), "args": ["explorer.k=0", "hydra.run.dir=../d1"]}])
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    done = forked_run.run([sys.executable, "-c", DRIVER], input=payload, env=env, timeout=300)
    (result,) = json.loads(done.stdout.splitlines()[-1])
    assert result["returncode"] == 2
    assert (tmp_path / "d1" / ".hydra" / "config.yaml").read_text() == "x\n"
    assert (tmp_path / "d1" / "kt-run.log").read_text() == "an earlier log\n"


def test_plain_parameter_overrides_pass_where_a_preset_lists_the_key_and_glob_sweeps_pass(tmp_path):
    """A --config-dir preset that sets transfer.map_params.scale may be overridden plainly (the
    check looked only in transfer/); glob(*) over a group is Hydra's to expand; label='' runs
    with the derived label, as before."""
    from kt import cli

    (tmp_path / "conf" / "experiment").mkdir(parents=True)
    (tmp_path / "conf" / "experiment" / "mymap.yaml").write_text(
        "# @package _global_\ntransfer:\n  map_params: {scale: 1.0}\n")
    folder = str(tmp_path / "conf")
    assert cli._check_overrides(["--config-dir", folder, "experiment=mymap", "transfer.map_params.scale=2.0"]) is None
    assert "add it with ++" in cli._check_overrides(["--config-dir", folder, "transfer.map_params.shift=2.0"])
    # A file the command does not read lists nothing for it (a review: any YAML counted)
    assert "add it with ++" in cli._check_overrides(["--config-dir", folder, "transfer.map_params.scale=2.0"])
    # A sweep over options of which one lists the key: Hydra stopped every job with "not in struct".
    (tmp_path / "conf" / "transfer").mkdir()
    (tmp_path / "conf" / "transfer" / "mine.yaml").write_text(
        "defaults: [pa, _self_]\nmap_class: m.Mine\nmap_params: {ridge: 1.0}\n")
    swept = ["--config-dir", folder, "-m", "transfer=mine,none", "transfer.map_params.ridge=5"]
    assert cli._check_overrides(swept) == (
        "transfer.map_params.ridge=5 is not allowed: transfer.map_params holds the keyword arguments "
        "of a class of one's own, and a plain override changes only one a config lists (transfer=none "
        "lists no map_params.ridge); add it with ++transfer.map_params.ridge=5")
    assert cli._check_overrides(["--config-dir", folder, "transfer=mine", "transfer.map_params.ridge=5"]) is None
    assert cli._check_overrides(["--config-dir", folder, "-m", "transfer=mine,none",
                                 "++transfer.map_params.ridge=5"]) is None
    assert cli._check_overrides(["-m", "transfer=glob(*)"]) is None
    assert "it sweeps over no value" in cli._check_overrides(["-m", "transfer=glob(zz*)"])
    # ~transfer ran lpa@180 silently; an empty run folder wrote into the current one.
    for deleted in ("~transfer", "~schedule.duration", "~transfer.threshold=0.01", "~seed"):
        assert cli._check_overrides([deleted]).startswith(
            f"{deleted} is not allowed: kt's groups and keys cannot be deleted"), deleted
    assert cli._check_overrides(["--config-dir", folder, "transfer=mine", "~transfer.map_params.ridge"]) is None
    assert cli._check_overrides(["hydra.run.dir=''"]).startswith("hydra.run.dir='' is not allowed")
    assert cli._check_overrides(["hydra.run.dir= "]).startswith("hydra.run.dir='' is not allowed")
    assert cli._check_overrides(["-m", "hydra.sweep.dir=", "seed=0,1"]).startswith("hydra.sweep.dir=''")
    assert cli._check_overrides(["hydra.run.dir=."]) is None
    assert "explorer.k is no group" in cli._check_overrides(["-m", "explorer.k=glob(*)"])
    from kt.config import Settings
    assert Settings(label="").validate().run_label == "lpa@180"


def test_the_digest_of_a_re_exported_class_follows_the_file_that_defines_it(tmp_path, monkeypatch):
    """mypkg/__init__.py importing Affine from mypkg/models.py: the digest hashed __init__.py, so
    an edit of models.py went unseen (a review)."""
    from kt.plugins import module_digest

    (tmp_path / "reexporting").mkdir()
    (tmp_path / "reexporting" / "__init__.py").write_text("from .models import Affine\n")
    (tmp_path / "reexporting" / "models.py").write_text("class Affine:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    module_digest.cache_clear()
    before = module_digest("reexporting.Affine")
    (tmp_path / "reexporting" / "models.py").write_text("class Affine:\n    pass  # edited\n")
    module_digest.cache_clear()
    assert before is not None and module_digest("reexporting.Affine") != before


def test_a_quoted_run_folder_is_checked_as_the_folder_hydra_reads():
    """hydra.sweep.dir='/x/a,b' (quoted for its comma, as reproduce.py --out /x/a,b writes it) was
    checked as the folder "'/x/a,b'" inside the current one, quotes and all."""
    from kt import cli

    assert cli._check_output_dir(["-m", "hydra.sweep.dir='/proc/a,b/runs'"]) == (
        "hydra.sweep.dir='/proc/a,b/runs' is not allowed: No such file or directory (/proc/a,b)")


def test_a_number_where_text_is_meant_is_refused_unless_it_reads_back_the_same():
    """label=1e3 named the curve "1000.0" (Hydra reads a float, the schema makes it text)."""
    from kt import cli

    assert cli._check_overrides(["label=1e3"]) == (
        "label=1e3 is not allowed: label is text, and Hydra reads 1000.0 there as a number, which "
        "would become '1000.0'; quote it: label=\"'1e3'\"")
    assert "there as a boolean" in cli._check_overrides(["label=true"])
    assert cli._check_overrides(["++label=1e3"]).endswith("quote it: ++label=\"'1e3'\"")  # was not checked
    assert cli._check_overrides(["++schedule.duration=abc"]).startswith("schedule.duration='abc' is not allowed")
    assert cli._check_overrides(["-m", "label=1e3,b"]).endswith("quote it: label=\"'1e3','b'\"")
    assert cli._check_overrides(["-m", "label=choice(1e3,b)"]).endswith("put each value that is text in single quotes")
    for same in (["label=5"], ["label=0.5"], ["label='1e3'"], ["-m", "label=0.5,b"], ["transfer.filter=none"],
                 ["-m", "label=range(3)"], ["-m", "label=choice(1,2)"], ["++label=x"]):  # range(3) reads back '0', '1', '2'
        assert cli._check_overrides(same) is None, same


def test_a_launcher_key_kt_s_file_lacks_and_conditions_without_a_preset_are_one_sentence():
    """hydra.launcher.n_job=2 and conditions.x=1 gave Hydra's multi-line "not in struct" dumps."""
    from kt import cli

    assert cli._check_launcher(["-m", "hydra/launcher=joblib", "hydra.launcher.n_job=2"]).startswith(
        "hydra.launcher.n_job=2 is not allowed: the joblib launcher has no key n_job (its keys: n_jobs, ")
    for fine in (["hydra.launcher.n_jobs=2"], ["hydra.launcher.verbose=1"], ["+hydra.launcher.extra=1"],
                 ["hydra.launcher._target_=hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"]):
        assert cli._check_launcher(["-m", "hydra/launcher=joblib", *fine]) is None, fine
    assert cli._check_launcher(["-m", "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=3"]) is None
    assert cli._check_overrides(["conditions.x=1"]).startswith(
        "conditions.x=1 is not allowed: conditions holds a preset's named conditions, and no preset is chosen")
    assert cli._check_overrides(["experiment=fig3a", "conditions.pa@60.seed=1"]) is None
    assert cli._check_overrides(["+conditions.x=1"]).startswith("+conditions.x=1 is not allowed")  # unused
    assert cli._check_overrides(["+conditions.mine={transfer:{method:pa}}", "condition=mine"]) is None


def run_patched(cwd, args, patch: str) -> dict:
    """One kt-run through ``DRIVER`` in ``cwd`` (``hydra.run.dir`` ``cwd/run``), with ``patch``
    (code) run after ``import kt.cli``: {returncode, stdout, stderr}."""
    driver = DRIVER.replace("import kt.cli\n", "import kt.cli\n" + textwrap.dedent(patch))
    payload = json.dumps([{"cwd": str(cwd), "args": [*args, f"hydra.run.dir={cwd / 'run'}"]}])
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    done = forked_run.run([sys.executable, "-c", driver], input=payload,
                          env={**env, "KT_NO_PROGRESS": "1"}, timeout=300)
    return json.loads(done.stdout.splitlines()[-1])[0]


def test_a_refused_run_keeps_log_lines_another_run_wrote_meanwhile(tmp_path):
    """Two single runs given one hydra.run.dir: the refused one truncated kt-run.log to its size
    before Hydra started, cutting the other run's lines (or deleted the log it had not made)."""
    assert run_driver([(tmp_path, ("seed=1", *SMALL))])[0].returncode == 0
    log = tmp_path / "run" / "kt-run.log"
    before = log.read_text()
    assert "seed 1: reaching rate" in before
    result = run_patched(tmp_path, ("seed=0", *SMALL), """\
        real = kt.cli.completed_config_hash
        def meanwhile(folder):  # another run logs a line while this one checks the folder
            with open(os.path.join(folder, "kt-run.log"), "a") as handle:
                handle.write("another run's line\\n")
            return real(folder)
        kt.cli.completed_config_hash = meanwhile
        """)
    assert result["returncode"] == 2 and "already holds results of a different configuration" in result["stderr"]
    assert log.read_text().startswith(before + "another run's line\n")
    # Alone, a refused run still takes out exactly its own lines.
    text = log.read_text()
    for refused in (("seed=0", *SMALL), ("seed=0", "explorer.noise=-1", *SMALL)):
        assert run_driver([(tmp_path, refused)])[0].returncode == 2
        assert log.read_text() == text


@pytest.mark.parametrize("other_seed, skipped", [(0, True), (1, False)])
def test_results_another_run_wrote_meanwhile_are_kept_and_this_configuration_s_count_as_done(tmp_path, other_seed, skipped):
    """Two sweeps over one folder: a job whose results another run wrote while it ran was
    refused ("choose another hydra.sweep.dir") though they were its own configuration's; now it
    is done. Another configuration's results are still never overwritten."""
    other = tmp_path / "other"
    other.mkdir()
    assert run_driver([(other, (f"seed={other_seed}", *SMALL))])[0].returncode == 0
    written = {name: (other / "run" / name).read_bytes() for name in ("results.csv", "results.json")}
    result = run_patched(tmp_path, ("seed=0", *SMALL), f"""\
        import kt.experiment, shutil
        real = kt.experiment.run
        def meanwhile(settings, **kwargs):  # another run finishes this folder while this one runs
            rows = real(settings, **kwargs)
            for name in ("results.csv", "results.json"):
                shutil.copy({str(other / 'run')!r} + "/" + name, {str(tmp_path / 'run')!r} + "/" + name)
            return rows
        kt.experiment.run = meanwhile
        """)
    if skipped:
        assert result["returncode"] == 0, result
        assert "(written by another run while this one ran)" in (tmp_path / "run" / "kt-run.log").read_text()
    else:
        assert result["returncode"] == 2, result
        assert "was written by another run while this one ran; refusing to overwrite it" in result["stderr"]
    assert {name: (tmp_path / "run" / name).read_bytes() for name in written} == written


def test_a_kept_file_never_replaces_one_kept_before_in_the_same_second(tmp_path):
    """Kept files were named to the second: a second damaged file kept in that second replaced
    the first (a probe)."""
    from kt.cli import _unused_name

    first = tmp_path / "results.csv.kept-20261217-061900"
    assert _unused_name(first) == first
    first.write_text("first")
    assert _unused_name(first) == tmp_path / "results.csv.kept-20261217-061900-2"
    (tmp_path / "results.csv.kept-20261217-061900-2").write_text("second")
    assert _unused_name(first).name == "results.csv.kept-20261217-061900-3"
