"""Where a sweep's time per job goes: Hydra's config composition, Hydra's job wrapper, kt's job
code, and the run itself.

Runs ``kt-run`` in this process with the given arguments (a multirun on Hydra's basic launcher,
whose jobs run here) and times four nested calls of every job: Hydra's ``load_sweep_config``
(composing the job's config), ``hydra.core.utils.run_job`` (the job wrapper, which includes
kt's), ``kt.cli.run_job`` (settings, run, results files) and ``kt.experiment.run`` (the
exploration, transfer and evaluations). Prints the median per job, the first job left out (it
imports and loads the compiled kernels).

    python scripts/job_overhead.py -m 'seed=range(40)' transfer=none hydra.sweep.dir=/tmp/overhead

Not a test: a measurement, as noisy as the machine.
"""

from __future__ import annotations

import sys
import time
import numpy as np

TIMES: dict = {}


def timed(owner, name: str, label: str) -> None:
    """Replace ``owner.name`` by a wrapper that records each call's seconds under ``label``."""
    function = getattr(owner, name)
    TIMES[label] = []  # the table lists the parts in this order

    def wrapper(*args, **kwargs):
        started = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            TIMES[label].append(time.perf_counter() - started)

    setattr(owner, name, wrapper)


def main(argv: list[str]) -> int:
    import hydra._internal.core_plugins.basic_launcher as basic_launcher
    import hydra.core.utils as hydra_utils
    from hydra._internal.config_loader_impl import ConfigLoaderImpl

    import kt.cli
    import kt.experiment

    timed(ConfigLoaderImpl, "load_sweep_config", "Hydra: compose the job's config")
    timed(hydra_utils, "run_job", "Hydra: run_job (includes kt's job)")
    basic_launcher.run_job = hydra_utils.run_job  # the launcher imported it by name
    timed(kt.cli, "run_job", "kt: the job (settings, run, results files)")
    timed(kt.experiment, "run", "kt: the run itself (kt.experiment.run)")
    sys.argv = ["kt-run", *argv]
    started = time.perf_counter()
    try:
        kt.cli.run_main()
    except SystemExit as stop:
        if stop.code:
            return int(stop.code)
    wall = time.perf_counter() - started
    jobs = len(TIMES["kt: the job (settings, run, results files)"])
    print(f"\n{jobs} job(s) in {wall:.1f} s wall; per job, median over jobs 2..{jobs}:")
    print("| part | median ms |\n|---|---|")
    for label, values in TIMES.items():
        rest = values[1:] or values
        # A resumed sweep skips its finished jobs before they run: no run to time.
        median = f"{np.median(rest) * 1e3:.1f}" if rest else "— (not called: every job skipped)"
        print(f"| {label} | {median} |")
    return 0


if __name__ == "__main__":
    if sys.argv[1:] in (["-h"], ["--help"]):  # every other argument is kt-run's
        print(__doc__)
        sys.exit(0)
    sys.exit(main(sys.argv[1:]))
