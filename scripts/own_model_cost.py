"""What a step costs with an inverse model of one's own (explorer.model_class): the Python loop
around the class, next to kt's compiled step, at the same number of stored samples.

    python scripts/own_model_cost.py [--arm two_link] [--n 10000] [--steps 2000] [--repeats 5]

Rows (median and min-max over the repeats, microseconds per step, all measured in this run):
kt's compiled step; a model that predicts a constant and learns nothing (the loop's own cost:
goal draw, noise, numpy forward kinematics, storing the sample); kt's nearest-neighbour model
behind the plain interface (tests/models_of_our_own.py's WrappedKNN), with explorer.model_batch
1 and 64.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))


class Constant:
    """Predicts the middle of every joint range; learns nothing."""

    def __init__(self, joint_limits):
        self.middle = np.asarray(joint_limits, dtype=float).mean(axis=1)

    def partial_fit(self, q, x):
        return self

    def predict(self, x):
        return np.tile(self.middle, (len(x), 1))


def explorer_with(arm, model_factory, batch: int, n: int, seed: int = 0):
    """A goal-babbling explorer whose model holds ``n`` samples (kt's model when no factory)."""
    from kt.explore import GoalBabbling
    from kt.models import NearestNeighbourInverse, OwnInverse

    store = NearestNeighbourInverse()
    learner = None if model_factory is None else OwnInverse(model_factory(arm), "bench", arm.n_joints)
    explorer = GoalBabbling.create(arm, store, np.random.default_rng(seed), learner=learner,
                                   learner_batch=batch)
    explorer.explore(n)
    return explorer


def per_step_us(explorer, steps: int, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        gc.disable()
        started = time.perf_counter()
        explorer.explore(steps)
        times.append((time.perf_counter() - started) / steps * 1e6)
        gc.enable()
    return times


def main(argv=None) -> int:
    from models_of_our_own import WrappedKNN

    from kt.robots import load_pair

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", default="two_link", choices=("two_link", "three_link"))
    parser.add_argument("--n", type=int, default=10_000, help="stored samples before timing")
    parser.add_argument("--steps", type=int, default=2000, help="steps per timed block")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    arm = load_pair(args.arm).target
    cases = [("kt's compiled step", None, 1),
             ("a constant model (the loop's own cost), model_batch=1", lambda a: Constant(a.joint_limits), 1),
             ("kt's k-NN behind predict/partial_fit, model_batch=1", lambda a: WrappedKNN(), 1),
             ("kt's k-NN behind predict/partial_fit, model_batch=64", lambda a: WrappedKNN(), 64)]
    explorer_with(arm, None, 1, 3000)  # compile or load the kernels first (not timed)
    print(f"{args.arm}, {args.n:,} samples stored, blocks of {args.steps} steps, {args.repeats} repeats")
    print("| case | us per step (median) | min-max |")
    print("|---|---|---|")
    reference = None
    for name, factory, batch in cases:
        times = per_step_us(explorer_with(arm, factory, batch, args.n), args.steps, args.repeats)
        median = float(np.median(times))
        reference = reference or median
        print(f"| {name} | {median:.2f} ({median / reference:.0f}x) | {min(times):.2f}-{max(times):.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
