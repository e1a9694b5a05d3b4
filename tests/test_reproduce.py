"""scripts/reproduce.py: presets side by side, and what a failed preset stops."""

import importlib.util
import signal
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "reproduce.py"


@pytest.fixture(scope="module")
def reproduce():
    spec = importlib.util.spec_from_file_location("reproduce_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _python(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def test_presets_run_side_by_side_and_all_finish(reproduce, tmp_path):
    marks = {name: tmp_path / name for name in "abc"}
    commands = {name: _python(f"import time, pathlib; time.sleep(0.3); pathlib.Path({str(path)!r}).touch()")
                for name, path in marks.items()}
    seconds, failure = reproduce.run_presets(commands, slots=3)
    assert failure is None and set(seconds) == set("abc") and all(p.exists() for p in marks.values())


def test_a_failed_preset_stops_the_queue_and_lets_the_running_one_finish(reproduce, tmp_path):
    done, late = tmp_path / "done", tmp_path / "late"
    commands = {
        "fails": _python("raise SystemExit(3)"),
        "running": _python(f"import time, pathlib; time.sleep(1.0); pathlib.Path({str(done)!r}).touch()"),
        "queued": _python(f"import pathlib; pathlib.Path({str(late)!r}).touch()"),
    }
    seconds, failure = reproduce.run_presets(commands, slots=2)
    assert failure == "fails failed (exit 3)"
    assert done.exists() and "running" in seconds  # its jobs are kept
    assert not late.exists() and "queued" not in seconds  # nothing starts after a failure


def test_every_preset_is_scheduled_once(reproduce):
    assert sorted(reproduce.LONGEST_FIRST) == sorted(reproduce.PRESETS)


def test_ctrl_c_stops_the_running_presets(reproduce, monkeypatch):
    started = []
    popen = reproduce.subprocess.Popen

    def recording_popen(*args, **kwargs):
        started.append(popen(*args, **kwargs))
        return started[-1]

    def interrupt(seconds):
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce.subprocess, "Popen", recording_popen)
    monkeypatch.setattr(reproduce.time, "sleep", interrupt)
    with pytest.raises(KeyboardInterrupt):
        reproduce.run_presets({"long": _python("import time; time.sleep(60)")}, slots=1)
    assert len(started) == 1 and started[0].returncode == -signal.SIGTERM  # stopped, not waited for


@pytest.mark.parametrize("out, said", [("/tmp/x/${now:%H}", "Hydra resolves as an interpolation"),
                                       ("/tmp/it's \"both\"", "cannot read it as one folder name, quoted or not")])
def test_an_out_hydra_would_read_as_something_else_is_refused_before_any_run(reproduce, out, said, capsys):
    """--out '/tmp/x/${now:%H}' ran every job in /tmp/x/02/runs, then kt-plot found no results."""
    with pytest.raises(SystemExit) as exit:
        reproduce.main(["--out", out])
    assert exit.value.code == 2 and said in capsys.readouterr().err


def test_an_out_with_a_comma_brackets_or_a_quote_is_quoted_and_the_runs_land_there(reproduce, kt_run, tmp_path):
    """--out /tmp/a,b was refused (Hydra sweeps over a comma), as were brackets and ': quoted now."""
    assert reproduce._sweep_dir_override("/tmp/a b/runs/fig3a") == "hydra.sweep.dir=/tmp/a b/runs/fig3a"
    assert reproduce._sweep_dir_override("/tmp/it's") == "hydra.sweep.dir=\"/tmp/it's\""
    sweep = tmp_path / "a,b (c) [d]" / "runs" / "fig3a"
    run = kt_run(tmp_path, "-m", reproduce._sweep_dir_override(str(sweep)), "schedule.duration=40",
                 "schedule.transfer_at=20", "seed=0,1")
    assert run.returncode == 0, run.stderr
    assert sorted(p.parent.name for p in sweep.glob("*/results.csv")) == [
        "schedule.duration=40,schedule.transfer_at=20,seed=0", "schedule.duration=40,schedule.transfer_at=20,seed=1"]
