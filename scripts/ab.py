"""Compare the speed of the working tree's kt with kt at another commit, in one process.

This machine's speed moves by up to a factor 2 between runs, so two `make bench` tables taken at
different times cannot show a 10 % change. Here both versions explore the same seeded model in
the same process, their timings interleaved repeat by repeat, so a slow spell hits both alike:

    python scripts/ab.py 0dfe285                       # steps at 10^3 and 10^5, evaluation
    python scripts/ab.py HEAD~1 --arm three_link --sizes 1e3,1e6

The other version is `git archive REF kt conf`, imported as the package `kt_ref` (its imports
rewritten), compiled afresh. Both models must hold the same samples (the same science), or the
comparison stops. Prints medians and the ratio REF / working tree; not a test, not a goal. Read
the ratio: each block starts cold after the other version ran (its code and data out of the
caches, the branch predictors trained on the other code), which both sides pay alike but which
makes a short block's us per step larger than `make bench` reports. Which version goes first
alternates between repeats. The noise floor: `python scripts/ab.py HEAD` with kt unchanged (the
same code on both sides) gave ratios of 0.97-1.03 for 2000-step blocks at 10^5 and for the
evaluation, and 0.99-1.14 for the 100-step blocks at 10^3, in four runs of 15 repeats.
"""

from __future__ import annotations

import argparse
import importlib
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench import model_arrays, timed  # scripts/bench.py, beside this file

ROOT = Path(__file__).resolve().parents[1]


def import_ref(ref: str, folder: Path):
    """kt at ``ref`` as the package ``kt_ref`` below ``folder``."""
    done = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "kt", "conf"], capture_output=True)
    if done.returncode != 0:
        raise SystemExit(f"ab.py: git cannot archive kt and conf at {ref!r}: "
                         f"{done.stderr.decode().strip()}")
    archive = done.stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    package = folder / "kt_ref"
    (folder / "kt").rename(package)
    (folder / "conf").rename(package / "conf")
    for path in package.rglob("*.py"):
        text = path.read_text()
        text = re.sub(r"\b(from|import) kt\b", r"\1 kt_ref", text)
        text = text.replace('"kt.conf"', '"kt_ref.conf"').replace("'kt.conf'", "'kt_ref.conf'")
        path.write_text(text)
    sys.path.insert(0, str(folder))
    return {name: importlib.import_module(f"kt_ref.{name}") for name in ("explore", "models", "robots", "evaluate")}


def current():
    sys.path.insert(0, str(ROOT))
    return {name: importlib.import_module(f"kt.{name}") for name in ("explore", "models", "robots", "evaluate")}


def explorer(kt, arm_name: str, seed: int):
    arm = kt["robots"].load_pair(arm_name).target
    model = kt["models"].NearestNeighbourInverse(k=3, weights="distance")
    return arm, model, kt["explore"].GoalBabbling.create(arm, model, np.random.default_rng(seed))


def state(model, ex):
    """Everything a block of steps changes, to put back before the next repeat: the model's
    arrays (``bench.model_arrays``) and the explorer's random streams."""
    arrays = model_arrays(model)
    streams = [(s, s._buffer, s._position) for s in (ex.goal_stream, ex.noise_stream)]
    return arrays, [a.copy() for a in arrays], streams, ex.n_own


def restore(saved, ex) -> None:
    arrays, copies, streams, n_own = saved
    for a, c in zip(arrays, copies):
        a[...] = c
    for stream, buffer, position in streams:
        stream._buffer, stream._position = buffer, position
    ex.n_own = n_own


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("ref", help="the other commit (anything git understands)")
    parser.add_argument("--arm", default="two_link")
    parser.add_argument("--sizes", default="1e3,1e5", help="stored samples, comma separated")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    sizes = [int(float(s)) for s in args.sizes.split(",")]
    with tempfile.TemporaryDirectory() as folder:
        versions = {"ref": import_ref(args.ref, Path(folder)), "tree": current()}
        runs = {name: explorer(kt, args.arm, args.seed) for name, kt in versions.items()}
        print(f"{args.arm}: {args.ref} (ref) against the working tree, {args.repeats} interleaved repeats")
        print("| measurement | ref median | tree median | ref / tree |\n|---|---|---|---|")
        for n in sizes:
            for arm, model, ex in runs.values():
                while model.n_stored < n:
                    ex.explore(min(n - model.n_stored, 1 << 16))
            a, b = (runs[v][1] for v in ("ref", "tree"))
            if not np.array_equal(a.coords_[:a.n_stored], b.coords_[:b.n_stored]):
                print(f"the two versions explored different samples by n={n}: not the same science")
                return 1
            steps = 100 if n < 10_000 else 2000
            saved, times = {}, {v: [] for v in runs}
            for v, (arm, model, ex) in runs.items():
                model.reserve(steps)
                saved[v] = state(model, ex)
            for repeat in range(args.repeats):
                for v in order(runs, repeat):
                    arm, model, ex = runs[v]
                    times[v].append(timed(ex.explore, steps) / steps * 1e6)
                    restore(saved[v], ex)
            report(f"{steps}-step block at n={n:,}, us per step (block time / steps)", times)
            if n == 100_000:
                evals = {}
                for v, (arm, model, ex) in runs.items():
                    points = arm.forward(arm.sample_joints(10_000, np.random.default_rng(1)))
                    evals[v] = (versions[v]["evaluate"].reaching_errors, arm, model, points)
                    evals[v][0](*evals[v][1:])
                if not np.array_equal(*(e[0](*e[1:]) for e in evals.values())):
                    print("the two versions' reaching errors differ: not the same science")
                    return 1
                times = {v: [] for v in runs}
                for repeat in range(args.repeats):
                    for v in order(evals, repeat):
                        times[v].append(timed(*evals[v]) * 1e3)
                report(f"fresh evaluation of 10^4 random reachable points at n={n:,}, ms", times)
    return 0


def order(versions: dict, repeat: int) -> list:
    """The versions in turn, the first one alternating between repeats (whichever runs second
    finds the caches as the first left them)."""
    names = list(versions)
    return names if repeat % 2 == 0 else names[::-1]


def report(label: str, times: dict) -> None:
    ref, tree = np.median(times["ref"]), np.median(times["tree"])
    print(f"| {label} | {ref:.3g} | {tree:.3g} | {ref / tree:.2f} |", flush=True)


if __name__ == "__main__":
    sys.exit(main())
