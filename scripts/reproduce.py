"""Run every paper experiment (10 seeds each) with kt-run on the joblib launcher, then kt-plot.

    python scripts/reproduce.py [--out outputs] [--jobs N] [--only fig3a fig3b ...]

Each preset's sweep goes to OUT/runs/<preset>/; figures to OUT/figures/, the report to
OUT/report.md. Jobs whose results.csv is complete for the same config are skipped, so running it
again after an interruption finishes the rest (delete OUT/runs to start over).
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


def _kt(command: str) -> str:
    local = Path(sys.executable).with_name(command)
    return str(local) if local.exists() else (shutil.which(command) or command)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="outputs")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    parser.add_argument("--only", nargs="+", choices=PRESETS, default=list(PRESETS))
    args = parser.parse_args(argv)
    out = Path(args.out)
    env = dict(os.environ, KT_NO_PROGRESS="1")
    started = time.perf_counter()
    timings = []
    for preset in args.only:
        t0 = time.perf_counter()
        command = [_kt("kt-run"), "-m", f"experiment={preset}", "hydra/launcher=joblib",
                   f"hydra.launcher.n_jobs={args.jobs}", f"hydra.sweep.dir={out / 'runs' / preset}"]
        print("$", " ".join(command), flush=True)
        result = subprocess.run(command, env=env, stdout=subprocess.DEVNULL)
        if result.returncode != 0:
            print(f"reproduce: {preset} failed (exit {result.returncode})", file=sys.stderr)
            return result.returncode
        timings.append((preset, time.perf_counter() - t0))
        print(f"  {preset}: {timings[-1][1]:.1f} s", flush=True)
    command = [_kt("kt-plot"), str(out / "runs"), "--out", str(out)]
    print("$", " ".join(command), flush=True)
    result = subprocess.run(command, env=env)
    total = time.perf_counter() - started
    print(f"reproduce: {total:.1f} s wall in all ({', '.join(f'{p} {s:.0f} s' for p, s in timings)}); "
          f"figures in {out / 'figures'}, report {out / 'report.md'}")
    return result.returncode


if __name__ == "__main__":
    raise SystemExit(main())
