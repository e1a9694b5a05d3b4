"""tests/forked_run.py: a process forked from the zygote behaves as the same command started anew,
and a run that the zygote cannot stand in for starts anew."""

from __future__ import annotations

import os
import subprocess
import sys

import forked_run
import pytest

NO_ZYGOTE = not hasattr(os, "fork") or os.environ.get("KT_TEST_FRESH") == "1"
pytestmark = pytest.mark.skipif(NO_ZYGOTE, reason="no os.fork, or KT_TEST_FRESH=1 starts all anew")

# What a process sees of itself; "kt.cli" in sys.modules tells a fork from a fresh start.
SELF = ("import os, sys; print(sys.argv, os.getcwd(), os.environ.get('KT_X'), sys.stdin.read(), "
        "repr(sys.path[0]), __name__); sys.stderr.write('to stderr'); "
        "print('forked' if 'kt.cli' in sys.modules else 'fresh'); raise SystemExit(3)")


def both(cmd, **kwargs):
    return forked_run.run(cmd, **kwargs), forked_run.run(cmd, fresh=True, **kwargs)


def test_a_fork_gets_its_arguments_folder_environment_input_output_and_exit_code(tmp_path):
    env = {**os.environ, "KT_X": "x"}
    forked, fresh = both([sys.executable, "-c", SELF, "a", "b"], cwd=tmp_path, env=env, input="in")
    expected = f"['-c', 'a', 'b'] {tmp_path} x in '' __main__\n"
    assert (forked.returncode, forked.stderr, fresh.returncode, fresh.stderr) == (
        3, "to stderr", 3, "to stderr")
    assert (forked.stdout, fresh.stdout) == (expected + "forked\n", expected + "fresh\n")


def test_a_script_runs_as_main_with_its_folder_first_on_the_path(tmp_path):
    script = tmp_path / "tool" / "script.py"
    script.parent.mkdir()
    script.write_text("import sys\nprint(sys.argv[1:], sys.path[0], __name__)\n")
    forked, fresh = both([sys.executable, script, "x"], cwd=tmp_path)
    assert forked.stdout == fresh.stdout == f"['x'] {script.parent} __main__\n"
    assert forked.returncode == fresh.returncode == 0


def test_an_error_a_signal_and_a_timeout_end_a_fork_as_they_end_a_process():
    for code, returncode, last in (("raise ValueError('bad')", 1, "ValueError: bad"),
                                   ("import os; os.kill(os.getpid(), 9)", -9, None)):
        forked, fresh = both([sys.executable, "-c", code])
        assert forked.returncode == fresh.returncode == returncode
        if last:
            assert forked.stderr.splitlines()[-1] == fresh.stderr.splitlines()[-1] == last
    with pytest.raises(subprocess.TimeoutExpired):
        forked_run.run([sys.executable, "-c", "import time; time.sleep(60)"], timeout=1)


def test_an_environment_read_at_start_up_starts_anew_and_kt_s_own_variables_fork():
    code = "import sys; print('kt.cli' in sys.modules)"
    extra = {"KT_THREADS": "1", "HYDRA_FULL_ERROR": "1", "PYTHONPATH": "/nowhere", "NUMBA_OPT": "0"}
    forked = {key: forked_run.run([sys.executable, "-c", code], env={**os.environ, key: value})
              for key, value in extra.items()}
    forked = {key: done.stdout for key, done in forked.items()}
    assert forked == {"KT_THREADS": "True\n", "HYDRA_FULL_ERROR": "True\n", "PYTHONPATH": "False\n",
                      "NUMBA_OPT": "False\n"}
    # another program, or this interpreter with options, is never forked
    assert forked_run.run([sys.executable, "-I", "-c", code]).stdout == "False\n"
