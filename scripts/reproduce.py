"""Run every paper experiment (10 seeds each) with kt-run, then kt-plot.

    python scripts/reproduce.py [--out outputs] [--jobs N] [--only fig3a fig3b ...]

Each preset's sweep goes to OUT/runs/<preset>/; figures to OUT/figures/, the report to
OUT/report.md. Jobs whose results.csv is complete for the same config are skipped, so running it
again after an interruption finishes the rest (delete OUT/runs to start over).

How the CPUs are used: up to ``--jobs`` presets run at once, each in one kt-run of its own, the
longest first; a preset's jobs run in that process (Hydra's basic launcher), or on the joblib
launcher with ``--jobs // presets at once`` workers when that is more than one (``--jobs`` at
least twice the presets it runs). Most of
a preset's jobs compute for less than 0.1 s, so a joblib pool per preset (its start-up, each
worker's imports, the pickling of every job) cost more than it gave on 2 CPUs; one process per
preset also lets every job of a preset reuse the seed's memoised domain-map fit.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

PRESETS = ("fig3a", "fig3b", "fig4", "fig4_uniform", "fig5", "negative_transfer")
# Longest first (the times reproduce.py prints on this 2-core machine: about 43, 30, 13, 12, 11
# and 11 s), so that the last preset to start is a short one.
LONGEST_FIRST = ("negative_transfer", "fig5", "fig3b", "fig3a", "fig4", "fig4_uniform")


def _kt(command: str) -> str:
    local = Path(sys.executable).with_name(command)
    return str(local) if local.exists() else (shutil.which(command) or command)


def run_presets(commands: dict, slots: int, env=None, poll: float = 0.05) -> tuple[dict, str | None]:
    """Run ``commands`` (preset -> argv, in order) with at most ``slots`` at once.

    Returns (preset -> seconds for those that succeeded, the first failure's message or None).
    After a failure no preset starts; the running ones finish (their jobs are kept). On Ctrl-C the
    running ones are stopped (results are written atomically: none is left half-written)."""
    queue, running, seconds, failure = list(commands), {}, {}, None
    try:
        while running or (queue and failure is None):
            while queue and failure is None and len(running) < slots:
                preset = queue.pop(0)
                print("$", " ".join(commands[preset]), flush=True)
                running[preset] = (subprocess.Popen(commands[preset], env=env, stdout=subprocess.DEVNULL),
                                   time.perf_counter())
            for preset, (process, started) in list(running.items()):
                if process.poll() is None:
                    continue
                del running[preset]
                if process.returncode == 0:
                    seconds[preset] = time.perf_counter() - started
                    print(f"  {preset}: {seconds[preset]:.1f} s", flush=True)
                elif failure is None:
                    failure = f"{preset} failed (exit {process.returncode})"
            time.sleep(poll)
    except KeyboardInterrupt:
        for process, _ in running.values():
            process.terminate()
            process.wait()
        raise
    return seconds, failure


def _sweep_dir_override(path: str) -> str:
    """``hydra.sweep.dir=PATH`` as Hydra's override grammar reads back as PATH: unquoted when it
    can, else in quotes (a comma would make a sweep, brackets or ``'`` cannot be read unquoted).
    ValueError for a ``${...}``, which Hydra resolves even in quotes (``${now:%H}`` ran every job
    in another folder than kt-plot read)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    if "${" in path:
        raise ValueError("it holds ${...}, which Hydra resolves as an interpolation")
    parser = OverridesParser.create()
    for written in (path, f"'{path}'", f'"{path}"'):
        try:
            if parser.parse_overrides([f"hydra.sweep.dir={written}"])[0].value() == path:
                return f"hydra.sweep.dir={written}"
        except Exception:  # noqa: BLE001 - Hydra's grammar refuses it this way; try the next
            continue
    raise ValueError("Hydra's override grammar cannot read it as one folder name, quoted or not "
                     "(its quotes or backslashes)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="outputs")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 2,
                        help="CPUs to use (default: all)")
    parser.add_argument("--only", nargs="+", choices=PRESETS, default=list(PRESETS))
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    out = Path(args.out)
    try:
        sweep_dirs = {p: _sweep_dir_override(str(out / "runs" / p)) for p in PRESETS}
    except ValueError as problem:
        parser.error(f"--out {args.out!r} is not allowed: {problem}; choose another folder")
    env = dict(os.environ, KT_NO_PROGRESS="1")
    started = time.perf_counter()
    presets = [p for p in LONGEST_FIRST if p in args.only]
    slots = min(args.jobs, len(presets))
    workers = args.jobs // slots
    launcher = ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={workers}"] if workers > 1 else []
    commands = {p: [_kt("kt-run"), "-m", f"experiment={p}", *launcher, sweep_dirs[p]]
                for p in presets}
    try:
        seconds, failure = run_presets(commands, slots, env)
    except KeyboardInterrupt:
        print("reproduce: interrupted; run it again to finish the rest (complete jobs are skipped)",
              file=sys.stderr)
        return 130
    if failure:
        print(f"reproduce: {failure}; its jobs' logs are in {out / 'runs'}", file=sys.stderr)
        return 1
    command = [_kt("kt-plot"), str(out / "runs"), "--out", str(out)]
    print("$", " ".join(command), flush=True)
    result = subprocess.run(command, env=env)
    total = time.perf_counter() - started
    print(f"reproduce: {total:.1f} s wall in all ({', '.join(f'{p} {seconds[p]:.0f} s' for p in presets)}; "
          f"{slots} at once); figures in {out / 'figures'}, report {out / 'report.md'}")
    return result.returncode


if __name__ == "__main__":
    raise SystemExit(main())
