"""Shared fixtures: composing kt's Hydra config in-process, and running ``kt-run`` as a user would.

``compose(*overrides)`` composes ``kt.conf/config.yaml`` exactly as ``kt-run`` does (the schema
registered, ``version_base="1.3"``) and returns the DictConfig; ``settings_for(*overrides)``
turns it into validated ``Settings``. ``kt_run(cwd, *overrides)`` runs the installed console
script in a process of its own (forked from one that has imported kt: tests/forked_run.py) with
``hydra.run.dir=<cwd>/run`` unless an override sets it.
``SMALL`` is a 60-second schedule that keeps every end-to-end run well under a second of compute.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import forked_run
import pytest
from hypothesis import settings as hypothesis_settings

# The property tests draw the same examples on every run (a seed of their own, from each test's
# source): a failure in CI fails again on any machine. HYPOTHESIS_PROFILE=explore draws anew.
hypothesis_settings.register_profile("kt", derandomize=True)
hypothesis_settings.register_profile("explore", derandomize=False)
hypothesis_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "kt"))

SMALL = ("schedule.duration=60", "schedule.eval_every=30", "schedule.transfer_at=30")

_WARMING: list = []  # the background compile of tests/warm_kernels.py, and its log


def pytest_sessionstart(session):
    """Compile the kernels later tests need on the core the first ones leave idle
    (tests/warm_kernels.py says which and why); ``KT_TEST_NO_WARM=1`` does not."""
    if os.environ.get("KT_TEST_NO_WARM") == "1" or hasattr(session.config, "workerinput"):
        return
    log = tempfile.TemporaryFile("w+")
    script = Path(__file__).with_name("warm_kernels.py")
    _WARMING.append((subprocess.Popen([sys.executable, str(script)], stdin=subprocess.DEVNULL,
                                      stdout=log, stderr=subprocess.STDOUT), log))


def pytest_sessionfinish(session, exitstatus):
    """Stop the background compile if it is still running (a short session); say if it failed
    (its kernels are then compiled by the tests that need them: only slower)."""
    while _WARMING:
        process, log = _WARMING.pop()
        if process.poll() is None:
            process.kill()
            process.wait()
        elif process.returncode != 0:
            log.seek(0)
            last = (log.read().strip().splitlines() or ["no output"])[-1]
            reporter = session.config.pluginmanager.get_plugin("terminalreporter")
            if reporter is not None:
                reporter.write_line(f"tests/warm_kernels.py failed (exit {process.returncode}: "
                                    f"{last}); the tests compiled its kernels themselves", yellow=True)
        log.close()


def kt_run_executable() -> str | None:
    """The ``kt-run`` beside the running interpreter (the project's venv), else on PATH."""
    beside = Path(sys.executable).parent / "kt-run"
    return str(beside) if beside.exists() else shutil.which("kt-run")


def run_kt(cwd: Path, *overrides: str, env: dict | None = None, timeout: float = 600.0,
           fresh: bool = False):
    """Run ``kt-run OVERRIDES`` in ``cwd``; return the CompletedProcess (text, never raises on rc).

    The run is forked from a process that has imported kt already (tests/forked_run.py says
    what that keeps and why); ``fresh=True`` starts the console script anew."""
    executable = kt_run_executable()
    if executable is None:
        pytest.skip("kt-run is not installed (pip install -e .)")
    args = list(overrides)
    if not any(a.startswith("hydra.run.dir=") for a in args):
        args.append(f"hydra.run.dir={Path(cwd) / 'run'}")
    environment = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    environment["KT_NO_PROGRESS"] = "1"
    environment.update(env or {})
    Path(cwd).mkdir(parents=True, exist_ok=True)
    return forked_run.run([executable, *args], cwd=cwd, env=environment, timeout=timeout,
                          fresh=fresh)


@pytest.fixture(scope="session")
def kt_run():
    """``kt_run(cwd, *overrides, env=None)`` -> CompletedProcess of the console script."""
    return run_kt


@pytest.fixture(scope="session")
def compose():
    """``compose(*overrides)`` -> the DictConfig ``kt-run`` would hand to its job (with the
    ``hydra`` node too if ``return_hydra_config=True``)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    from kt.config import register_schemas

    register_schemas()

    def _compose(*overrides: str, return_hydra_config: bool = False):
        with initialize_config_module(config_module="kt.conf", version_base="1.3"):
            with warnings.catch_warnings():
                # conf/hydra/launcher/*.yaml shadow the plugins' schemas on purpose (see kt.cli)
                warnings.filterwarnings("ignore", message=r"\s*'hydra/launcher/")
                return hydra_compose(config_name="config", overrides=list(overrides),
                                     return_hydra_config=return_hydra_config)

    return _compose


@pytest.fixture(scope="session")
def settings_for(compose):
    """``settings_for(*overrides)`` -> validated ``kt.config.Settings`` (raises ConfigError)."""
    from kt.config import settings_from_config

    return lambda *overrides: settings_from_config(compose(*overrides), overrides)
