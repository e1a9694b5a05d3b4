"""make bench: how fast kt explores, evaluates and runs, against a brute-force reference.

Prints one markdown table (median and spread over repeats, the reference's median, the ratio
reference / kt, the issue's goal and whether it is met) and a line describing the machine.

    python scripts/bench.py [--quick] [--repeats N] [--reproduce] [--json PATH]
    make bench BENCH_ARGS="--quick"

What is measured (every timing goes through the code ``kt-run`` uses):

1. One goal-babbling step (goal draw, inverse prediction, noise, forward kinematics, insertion):
   ``GoalBabbling.explore(block)`` on the target arm of ``two_link`` and ``three_link``, with the
   composed default explorer settings, once the model holds 10^3, 10^4, 10^5, 10^6 samples
   (filling it is not timed). Each repeat continues the same explorer, so the model grows by one
   block per repeat; the table says by how much. Up to 10^4 samples, where a block lasts well
   under a millisecond and is easily disturbed, each of at least 15 repeats starts from the same
   model instead (its arrays restored in place). A step's cost is a block's time less the fixed
   cost of one ``explore`` call (the median of 21 ``explore(1)``), over the block's other steps,
   so that short blocks at 10^3 carry no more call overhead than long ones at 10^6. The flatness
   row is cost(10^6) / cost(10^3).
   The same at 10^3 and 10^6 with ``explorer.goal_region=workspace`` (goals inside the reachable
   set, none of them far from every sample), and, at 10^6, the query cost for box goals within
   1 cm of a sample and for farther ones, cold (every goal new) and warm (a few goals repeated,
   their tree paths in cache).
2. A plain numpy brute-force step (argpartition over every stored position, inverse-distance
   weights, noise, clip, forward kinematics, append into a preallocated array), on a copy of the
   same stored samples, at 10^3, 10^4 and 10^5: the ratio column is brute / kt.
3. Evaluation: ``kt.evaluate.reaching_errors`` (predict + clip + forward kinematics) for 10^4
   test points (``evaluation_points`` on a grid fine enough for 10^4, in kt's order) against a
   model of 10^5 samples; references: numpy brute force (timed on a subset of the points and
   scaled linearly, stated in the row) and a freshly built ``scipy.spatial.cKDTree`` plus the same
   weighting and kinematics. Also 10^4 random reachable points in random order (a stress case).
4. Memory: a fresh subprocess explores a three-link model to 10^6 samples (past the memory
   budget the rest is inserted as uniform commands: memory depends on n, not on how the samples
   came) and reports its peak resident set, its RSS before and after, and the model's own arrays.
   The peak is ``VmHWM``: ``ru_maxrss`` survives ``execve`` and would report the parent's peak.
   The goal is judged on the growth of the resident set while the model is built (the interpreter
   with numpy, numba and Hydra already holds ~185 MB before the first sample; printed too).
5. Full runs of ``kt.experiment.run`` with Hydra-composed settings: the default two-link run (LPA
   at 180 s, 1000 s), a three-link LPA run (5000 s; each repeat fits its domain map afresh, and
   once more with the fit memoised, as a sweep's next condition of the same seed) and a long
   three-link run
   (``schedule.duration=200000 transfer=none``, with ``schedule.eval_every=20000`` and with the
   default 60 s, i.e. 3335 evaluations: 0, 60, ..., 199980 and 200000).
6. Memory latency: nanoseconds per dependent load (a pointer chase) in working sets of 256 KB,
   4 MB and 64 MB. A query walks ~20 tree levels whose rows depend on each other; at 10^3 samples
   they sit in the first-level cache, at 10^6 most of the lower levels come from memory, so this
   row is the context of the flatness row. It is measured twice: with the transparent huge pages
   numpy asks Linux for (as kt's arrays get them), and with them off, which adds the cost of
   translating addresses (TLB misses) to that of the memory itself.
7. With ``--reproduce``: the wall time of ``make reproduce OUT=<tmpdir>`` (start-up included; run
   as ``make -o .venv/.installed reproduce`` so that a stamp older than pyproject.toml does not
   reinstall the environment during the measurement).

Filling a model to 10^6 samples costs as much as the exploration does; ``--build-budget``
bounds it per arm (a size not reached within it is reported as such, never extrapolated).
Timings are never asserted in tests: this script is the measurement.
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ARMS = ("two_link", "three_link")
SIZES = (1_000, 10_000, 100_000, 1_000_000)
BRUTE_STEPS = {1_000: 400, 10_000: 200, 100_000: 30}  # steps per repeat of the reference
RESTORE_UP_TO = 10_000  # sizes whose short blocks repeat from the same model
EVAL_SIZE = 100_000
EVAL_POINTS = 10_000
GOALS = {
    "step_us_at_1e5": 15.0,  # us per step with 10^5 stored samples
    "flatness": 1.5,  # cost(10^6) / cost(10^3)
    "eval_ms": 10.0,  # 10^4 test points, model of 10^5 samples
    "memory_mb": 150.0,  # a three-link model of 10^6 samples, resident
    "long_run_s": 10.0,  # "a 2x10^5-step three-link run in seconds"
    "reproduce_s": 180.0,  # make reproduce, 10 seeds, start-up included
}


# ----------------------------------------------------------------------------- helpers
def _status_mb(key: str) -> float:
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def rss_mb() -> float:
    return _status_mb("VmRSS")


def peak_rss_mb() -> float:
    """Peak resident set of this process, MB.

    ``ru_maxrss`` (KB on Linux) survives ``execve``: a worker started by a big parent reports the
    parent's peak. ``VmHWM`` belongs to the worker's own address space, so it wins when present.
    """
    hwm = _status_mb("VmHWM")
    return hwm if np.isfinite(hwm) else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def summary(values) -> dict:
    """Median and spread (interquartile range from 4 repeats on, else min-max)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {"median": float("nan"), "lo": float("nan"), "hi": float("nan"), "kind": "", "n": 0}
    if v.size >= 4:
        lo, hi, kind = np.percentile(v, 25), np.percentile(v, 75), "IQR"
    else:
        lo, hi, kind = v.min(), v.max(), "min-max"
    return {"median": float(np.median(v)), "lo": float(lo), "hi": float(hi), "kind": kind, "n": int(v.size)}


def timed(fn, *args) -> float:
    """Seconds for one call of fn, with the garbage collector switched off during it."""
    gc.disable()
    try:
        started = time.perf_counter()
        fn(*args)
        return time.perf_counter() - started
    finally:
        gc.enable()


def settings_for(*overrides):
    from hydra import compose, initialize_config_module

    from kt.config import register_schemas, settings_from_config

    register_schemas()
    with initialize_config_module("kt.conf", version_base="1.3"):
        return settings_from_config(compose("config", overrides=list(overrides)))


def robot_overrides(arm: str) -> list[str]:
    return [f"robot={arm}", f"schedule={arm}"]


def make_explorer(arm_name: str, seed: int, *overrides):
    """The explorer ``kt.experiment.run`` builds, with the composed explorer settings."""
    from kt.explore import GoalBabbling
    from kt.models import NearestNeighbourInverse
    from kt.robots import load_pair

    cfg = settings_for(*robot_overrides(arm_name), *overrides).explorer
    arm = load_pair(arm_name).target
    model = NearestNeighbourInverse(k=cfg.k, weights=cfg.weights)
    explorer = GoalBabbling.create(arm, model, np.random.default_rng(seed), noise=cfg.noise,
                                   goal_region=cfg.goal_region, goal_cell=cfg.goal_cell,
                                   motor_babbling=cfg.motor_babbling)
    return arm, model, explorer, cfg


def fill(explorer, n: int, deadline: float) -> bool:
    """Explore until the model holds n samples or the deadline passes; True if n was reached."""
    model = explorer.model
    per_step = 5e-6
    while model.n_stored < n:
        left = deadline - time.perf_counter()
        if left <= 0:
            return False
        chunk = int(min(n - model.n_stored, 1 << 16, max(1000, 0.5 * left / per_step)))
        started = time.perf_counter()
        explorer.explore(chunk)
        per_step = max((time.perf_counter() - started) / chunk, 1e-7)
    return True


def model_arrays(model) -> list:
    """The arrays a step writes to: the tree's (``nodes`` and ``split`` share one buffer) and the
    per-sample arrays. Restoring their contents restores the model."""
    coords, bxy, bid, nodes, split, state, _ = model.tree_
    return [coords, bxy, bid, nodes, split, state, model.q_, model.group_, model.active_]


def model_nbytes(model) -> int:
    """Bytes of the arrays in use: the tree's rows up to its counts, and the per-sample arrays."""
    from kt import kdtree

    coords, bxy, bid, nodes, split, state, _ = model.tree_
    n, n_nodes, n_blocks = (int(state[i]) for i in (kdtree.N_POINTS, kdtree.N_NODES, kdtree.N_BLOCKS))
    rows = [(coords, n), (bxy, n_blocks), (bid, n_blocks), (nodes, n_nodes), (split, n_nodes),
            (model.q_, n), (model.group_, n), (model.active_, n)]
    return int(sum(array[:used].nbytes for array, used in rows))


# ----------------------------------------------------------------------------- references
def brute_force_steps(q_stored, x_stored, steps, rng, low, high, sigma, lower, upper, lengths,
                      k=3):
    """The plain numpy goal-babbling loop: per step a search over every stored sample."""
    n0, d = q_stored.shape
    Q = np.empty((n0 + steps, d))
    X = np.empty((n0 + steps, x_stored.shape[1]))
    Q[:n0] = q_stored
    X[:n0] = x_stored

    def run():
        n = n0
        for _ in range(steps):
            goal = low + rng.random(2) * (high - low)
            diff = X[:n] - goal
            d2 = np.sum(diff * diff, axis=1)
            nearest = np.argpartition(d2, k)[:k]
            dist = np.sqrt(d2[nearest])
            weights = (dist == 0).astype(float) if np.any(dist == 0) else 1.0 / dist
            q = weights @ Q[nearest] / weights.sum()
            q = np.clip(q + rng.standard_normal(d) * sigma, lower, upper)
            angles = np.cumsum(q)
            X[n, 0] = lengths @ np.cos(angles)
            X[n, 1] = lengths @ np.sin(angles)
            Q[n] = q
            n += 1

    return run


def _weighted_errors(arm, q_stored, d2, nearest, points):
    dist = np.sqrt(d2)
    exact = dist[:, :1] == 0
    weights = np.where(exact, (dist == 0).astype(float), 1.0 / np.where(dist == 0, 1.0, dist))
    q = np.einsum("rk,rkd->rd", weights, q_stored[nearest]) / weights.sum(axis=1, keepdims=True)
    return np.linalg.norm(arm.forward(arm.clip(q)) - points, axis=1)


def brute_force_eval(arm, q_stored, x_stored, points, k=3):
    chunk = max(1, 1_000_000 // len(x_stored))  # temporaries of ~8 MB
    for start in range(0, len(points), chunk):
        p = points[start:start + chunk]
        d2 = (p[:, None, 0] - x_stored[None, :, 0]) ** 2 + (p[:, None, 1] - x_stored[None, :, 1]) ** 2
        nearest = np.argpartition(d2, k, axis=1)[:, :k]
        _weighted_errors(arm, q_stored, np.take_along_axis(d2, nearest, axis=1), nearest, p)


def ckdtree_eval(arm, q_stored, x_stored, points, k=3):
    from scipy.spatial import cKDTree

    dist, nearest = cKDTree(x_stored).query(points, k=k, workers=-1)  # kt's evaluation threads too
    _weighted_errors(arm, q_stored, dist ** 2, nearest, points)


# ----------------------------------------------------------------------------- measurements
def step_sweep(arm_name, sizes, repeats, block, brute_sizes, budget, eval_points, brute_points,
               seed=0, log=print, overrides=(), by_goal_kind=True):
    """Per-step cost of kt and of the brute-force loop at each stored size; evaluation at 10^5;
    with ``by_goal_kind``, the query cost of near and far goals at the largest size."""
    arm, model, explorer, cfg = make_explorer(arm_name, seed, *overrides)
    limits = arm.limits_array
    lower, upper = limits[:, 0].copy(), limits[:, 1].copy()
    sigma = cfg.noise * (upper - lower)
    rng = np.random.default_rng(1000 + seed)
    deadline = time.perf_counter() + budget
    out = {"sizes": [], "eval": None, "call_overhead_us": None}
    for n in sizes:
        started = time.perf_counter()
        reached = fill(explorer, n, deadline)
        build_s = time.perf_counter() - started
        entry = {"n": n, "reached": reached, "stored": model.n_stored, "build_s": build_s, "budget": budget}
        out["sizes"].append(entry)
        if not reached:
            log(f"  {arm_name}: {n} samples not reached within the {budget:.0f} s build budget "
                f"(stopped at {model.n_stored})")
            break
        if n == EVAL_SIZE and eval_points:
            out["eval"] = eval_measure(arm, model, eval_points, repeats, rng, brute_points)
        if n in brute_sizes:
            q_stored, x_stored, _ = model.samples()
            times = []
            for _ in range(repeats):
                steps = brute_sizes[n]
                loop = brute_force_steps(q_stored, x_stored, steps, rng, explorer.region.low,
                                         explorer.region.high, sigma, lower, upper,
                                         arm.lengths_array, cfg.k)
                times.append(timed(loop) / steps * 1e6)
            entry["brute_us"] = times
        steps = int(min(block, max(100, n // 10)))
        gc.collect()
        # A step's own cost: a block's time less the fixed cost of one explore() call (the
        # median time of explore(1), one step included), over the block's other steps. Without
        # this, 100-step blocks at 10^3 would carry ~0.2 us of call overhead per step that
        # 2000-step blocks at 10^6 do not, and flatter the flatness ratio.
        one = float(np.median([timed(explorer.explore, 1) for _ in range(21)]))
        n_start = model.n_stored
        if n <= RESTORE_UP_TO:
            # Short blocks are easily disturbed: more repeats, each from the same model (its
            # arrays restored in place), so that n does not drift with the repeats.
            model.reserve(steps + 1)
            saved, n_own = [a.copy() for a in model_arrays(model)], explorer.n_own
            times = []
            for _ in range(max(repeats, 15)):
                times.append(timed(explorer.explore, steps))
                for a, copy in zip(model_arrays(model), saved):
                    a[...] = copy
                explorer.n_own = n_own
            n_end = n_start + steps
        else:
            times = [timed(explorer.explore, steps) for _ in range(repeats)]
            n_end = model.n_stored
        entry["kt_us"] = [(t - one) / (steps - 1) * 1e6 for t in times]
        entry["call_us"] = one * 1e6
        entry["block"] = steps
        entry["range"] = (n_start, n_end)
        entry["restored"] = n <= RESTORE_UP_TO
        log(f"  {arm_name} n={n:>9,}: kt {np.median(entry['kt_us']):8.2f} us/step"
            + (f", brute {np.median(entry['brute_us']):8.1f} us/step" if "brute_us" in entry else "")
            + f" (filled in {build_s:.1f} s)")
        if n == EVAL_SIZE and eval_points:
            out["incremental"] = incremental_eval(arm, model, explorer, repeats)
    if by_goal_kind and model.n_stored >= min(sizes):
        out["goals"] = query_by_goal_kind(explorer, model, repeats)
    # The fixed cost of one explore() call (kt-run calls it once per evaluation interval).
    gc.collect()
    calls = [timed(explorer.explore, 1) * 1e6 for _ in range(max(100, 20 * repeats))]
    out["call_overhead_us"] = calls
    out["call_overhead_n"] = model.n_stored
    return out


def _knn_each():
    """A compiled loop of ``kdtree.knn``, one goal after another: the exploration's query path
    (``model.predict`` interleaves goals with ``knn_many`` instead)."""
    from numba import njit

    from kt import kdtree

    @njit(cache=False)
    def knn_each(tree, active, goals, k, repeat):
        stack_node, stack_box = np.empty((1, kdtree.STACK_SIZE), np.int64), np.empty((1, kdtree.STACK_SIZE))
        best_d2, best_i = np.empty((1, k)), np.empty((1, k), np.int64)
        total = 0
        for _ in range(repeat):
            for r in range(goals.shape[0]):
                total += kdtree.knn(tree, active, goals[r], k, stack_node, stack_box, best_d2, best_i, 0)
        return total

    return knn_each


def query_by_goal_kind(explorer, model, repeats, n_goals=20_000, seed=5, warm_goals=50):
    """us per k-NN query (the exploration's ``kdtree.knn``) for box goals within 1 cm of a stored
    sample and for farther ones: cold (every goal new, as in exploration) and warm (the same
    ``warm_goals`` goals again and again, so their tree paths stay in cache). Warm against cold
    splits a query's cost into work and waiting for memory."""
    from scipy.spatial import cKDTree

    knn_each = _knn_each()
    goals = explorer.region.goals(np.random.default_rng(seed).random((n_goals, 3)))
    nearest, _ = cKDTree(model.coords_[:model.n_stored]).query(goals, k=1)
    out = {"n": model.n_stored, "warm_goals": warm_goals}
    for kind, pick in (("near", nearest < 0.01), ("far", nearest >= 0.01)):
        chosen = np.ascontiguousarray(goals[pick])
        few = np.ascontiguousarray(chosen[:warm_goals])
        again = max(1, len(chosen) // max(len(few), 1))
        knn_each(model.tree_, model.active_, few, model.k, 1)
        out[kind] = [timed(knn_each, model.tree_, model.active_, chosen, model.k, 1)
                     / max(len(chosen), 1) * 1e6 for _ in range(repeats)]
        out[kind + "_warm"] = [timed(knn_each, model.tree_, model.active_, few, model.k, again)
                               / max(again * len(few), 1) * 1e6 for _ in range(repeats)]
        out[kind + "_share"] = float(pick.mean())
    return out


def incremental_eval(arm, model, explorer, repeats, new=60, spacing=0.02):
    """ms per evaluation of a run's test points (the default 2 cm grid) after ``new`` samples, the
    way kt-run evaluates every 60 s; the exploration in between is not timed."""
    from kt.evaluate import Evaluator, evaluation_points

    points = evaluation_points(arm, spacing)
    evaluator = Evaluator(arm, model, points)
    evaluator.errors()
    times = []
    for _ in range(10 * repeats):
        explorer.explore(new)
        times.append(timed(evaluator.errors) * 1e3)
    return {"ms": times, "points": len(points), "new": new, "n": model.n_stored}


def test_points(arm, n_points):
    """kt's own test points (``evaluation_points``), on a grid fine enough for ``n_points``, taken
    evenly in kt's order (the order the evaluation queries them in)."""
    from kt.evaluate import evaluation_points

    spacing = 0.02
    count = len(evaluation_points(arm, spacing))
    spacing *= 0.97 * np.sqrt(count / n_points)
    while len(evaluation_points(arm, spacing)) < n_points:
        spacing *= 0.95
    points = evaluation_points(arm, spacing)
    return np.ascontiguousarray(points[np.linspace(0, len(points) - 1, n_points).astype(int)]), spacing


def eval_measure(arm, model, n_points, repeats, rng, brute_points=500):
    """reaching_errors on n_points test points (and on as many random reachable points, in random
    order: no locality between consecutive queries), with the two references on the test points."""
    from kt.evaluate import reaching_errors
    from kt.threads import cpus

    points, spacing = test_points(arm, n_points)
    scattered = arm.forward(arm.sample_joints(n_points, rng))
    reaching_errors(arm, model, points[:10])
    kt_ms = [timed(reaching_errors, arm, model, points) * 1e3 for _ in range(repeats)]
    scattered_ms = [timed(reaching_errors, arm, model, scattered) * 1e3 for _ in range(repeats)]
    threads = cpus()
    chosen = os.environ.get("KT_THREADS")
    os.environ["KT_THREADS"] = "1"  # the same evaluation on one thread (kt.threads)
    try:
        one_thread_ms = [timed(reaching_errors, arm, model, points) * 1e3 for _ in range(repeats)]
    finally:
        if chosen is None:
            del os.environ["KT_THREADS"]
        else:
            os.environ["KT_THREADS"] = chosen
    q_stored, x_stored, _ = model.samples()
    subset = points[:: max(1, n_points // brute_points)][:brute_points]
    scale = n_points / len(subset)
    brute_ms = [timed(brute_force_eval, arm, q_stored, x_stored, subset) * 1e3 * scale
                for _ in range(max(1, min(3, repeats - 2)))]
    ckd_ms = [timed(ckdtree_eval, arm, q_stored, x_stored, points) * 1e3 for _ in range(repeats)]
    return {"kt_ms": kt_ms, "scattered_ms": scattered_ms, "one_thread_ms": one_thread_ms,
            "threads": threads, "brute_ms": brute_ms,
            "brute_subset": len(subset), "ckdtree_ms": ckd_ms, "n_model": model.n_stored,
            "n_points": n_points, "spacing": spacing}


def huge_pages_mode() -> str:
    """Linux's transparent-huge-page mode, the bracketed word of its setting ('madvise': pages
    only for memory that asks, as numpy's large arrays do)."""
    try:
        text = Path("/sys/kernel/mm/transparent_hugepage/enabled").read_text()
    except OSError:
        return "unknown"
    return text.split("[", 1)[1].split("]", 1)[0] if "[" in text else text.strip()


def memory_latency(sizes_mb=(0.25, 4.0, 64.0), loads=2_000_000, repeats=3,
                   huge_pages: bool = True) -> dict:
    """Nanoseconds per dependent load (a pointer chase through a random cycle) in working sets of
    ``sizes_mb``: what a tree level costs when its row is not in cache. numpy asks Linux for
    transparent huge pages for large arrays (madvise); ``huge_pages=False`` turns that off for
    these arrays, to see how much of the cost is address translation (TLB misses)."""
    from numba import njit

    multiarray = (getattr(np, "_core", None) or np.core).multiarray  # numpy 2 / numpy 1.x

    @njit(cache=False)
    def chase(following, steps):
        p = 0
        for _ in range(steps):
            p = following[p]
        return p

    out = {}
    rng = np.random.default_rng(0)
    was = multiarray._get_madvise_hugepage()
    multiarray._set_madvise_hugepage(huge_pages)
    try:
        for mb in sizes_mb:
            n = int(mb * 2**20 / 8)
            order = rng.permutation(n)
            following = np.empty(n, dtype=np.int64)
            following[order] = np.roll(order, 1)
            chase(following, 1000)
            out[mb] = [timed(chase, following, loads) / loads * 1e9 for _ in range(repeats)]
    finally:
        multiarray._set_madvise_hugepage(was)
    return out


def memory_worker(n: int, budget: float) -> dict:
    """(In a fresh process) explore a three-link model to n samples; resident memory in MB."""
    from kt.models import OWN

    arm, model, explorer, _ = make_explorer("three_link", 0)
    explorer.explore(100)  # loads the compiled code: part of the baseline, not of the model
    before = rss_mb()
    peak_before = peak_rss_mb()
    started = time.perf_counter()
    reached = fill(explorer, n, time.perf_counter() + budget)
    explored = model.n_stored
    if not reached:  # out of time: the rest as uniform commands (memory depends on n, not on how)
        rng = np.random.default_rng(7)
        while model.n_stored < n:
            q = arm.sample_joints(min(n - model.n_stored, 1 << 16), rng)
            model.partial_fit(q, arm.forward(q), group=OWN)
    return {"n": model.n_stored, "explored": explored, "seconds": time.perf_counter() - started,
            "rss_before_mb": before, "peak_before_mb": peak_before, "rss_after_mb": rss_mb(),
            "peak_mb": peak_rss_mb(), "model_mb": model_nbytes(model) / 2**20,
            "ru_maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def memory_measure(n: int, budget: float, log=print) -> dict | None:
    command = [sys.executable, __file__, "--_memory-worker", str(n), "--build-budget", str(budget)]
    result = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    if result.returncode != 0:
        log(f"  memory worker failed:\n{result.stderr[-2000:]}")
        return None
    data = json.loads(result.stdout.strip().splitlines()[-1])
    log(f"  memory: {data['n']:,} samples ({data['explored']:,} explored) peak {data['peak_mb']:.0f} MB, "
        f"before {data['rss_before_mb']:.0f} MB, model arrays {data['model_mb']:.0f} MB")
    return data


def full_runs(specs, log=print) -> list[dict]:
    """Each repeat a whole run as a sweep job's first run of its seed: the process's memo of
    domain-map fits (``kt.experiment.fit_domain_map``) is emptied first, or every repeat after
    the first would reuse the first one's fit. A spec with a fourth item ``True`` times the
    other case: the fit memoised by a run before (a sweep's other conditions of the same seed)."""
    from kt import experiment
    from kt.experiment import run

    warnings.filterwarnings("ignore")
    run(settings_for("schedule.duration=120", "schedule.transfer_at=60"))  # loads compiled code
    results = []
    for name, overrides, repeats, *extra in specs:
        memo = bool(extra and extra[0])
        settings = settings_for(*overrides)
        if memo:
            run(settings)
        times = []
        for _ in range(repeats):
            if not memo:
                experiment._FITS.clear()
            started = time.perf_counter()
            rows = run(settings)
            times.append(time.perf_counter() - started)
        results.append({"name": name, "overrides": overrides, "seconds": times,
                        "reaching_rate": rows[-1]["reaching_rate"]})
        log(f"  {name}: {np.median(times):.2f} s (final reaching rate {rows[-1]['reaching_rate']:.3f})")
    return results


def reproduce_measure(timeout: float, log=print) -> dict:
    if not (ROOT / "scripts" / "reproduce.py").exists() or shutil.which("make") is None:
        return {"available": False, "why": "scripts/reproduce.py or make missing"}
    with tempfile.TemporaryDirectory(prefix="kt-bench-reproduce-") as out:
        started = time.perf_counter()
        try:
            # -o: the environment exists (this script runs in it); never let a stale stamp
            # reinstall it in the middle of a measurement.
            result = subprocess.run(["make", "-o", ".venv/.installed", "reproduce", f"OUT={out}"],
                                    cwd=ROOT, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {"available": True, "seconds": time.perf_counter() - started, "ok": False,
                    "why": f"timed out after {timeout:.0f} s"}
        seconds = time.perf_counter() - started
    if result.returncode != 0 and "No rule to make target" in result.stderr:
        return {"available": False, "why": "no make reproduce target"}
    log(f"  make reproduce: {seconds:.1f} s (exit {result.returncode})")
    return {"available": True, "seconds": seconds, "ok": result.returncode == 0,
            "why": "" if result.returncode == 0 else result.stderr.strip()[-300:]}


# ----------------------------------------------------------------------------- report
def machine_line() -> str:
    import numba

    cpu = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True).stdout.strip() or "?"
    except OSError:
        commit = "?"
    extra = f", OPENBLAS_CORETYPE={os.environ['OPENBLAS_CORETYPE']}" if "OPENBLAS_CORETYPE" in os.environ else ""
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    return (f"machine: nproc {os.cpu_count()}, {cpu}, python {platform.python_version()}, "
            f"numpy {np.__version__}, numba {numba.__version__}, commit {commit} (working tree as is), "
            f"load {load}{extra}, {datetime.datetime.now().isoformat(timespec='seconds')}")


def fmt(value, unit=""):
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "—"
    if abs(value) >= 100:
        text = f"{value:,.0f}"
    elif abs(value) >= 10:
        text = f"{value:.1f}"
    else:
        text = f"{value:.2f}"
    return f"{text} {unit}".strip()


def spread(s, unit=""):
    return f"{s['kind']} {fmt(s['lo'])}–{fmt(s['hi'], unit)} (n={s['n']})" if s["n"] else "—"


def verdict(value, goal):
    if goal is None or value is None or not np.isfinite(value):
        return "—"
    return "meets" if value <= goal else "misses"


def build_table(results, args) -> list[str]:
    rows = []

    def add(name, s=None, median=None, unit="", ref=None, ratio=None, goal_text="—", verdict_text="—",
            spread_text=None):
        med = s["median"] if s is not None else median
        rows.append([name, fmt(med, unit), spread_text if spread_text is not None else (spread(s, unit) if s else "—"),
                     ref if ref is not None else "—", ratio if ratio is not None else "—", goal_text,
                     verdict_text])

    for arm in ARMS:
        sweep = results["steps"].get(arm)
        if sweep is None:
            continue
        medians = {}
        for entry in sweep["sizes"]:
            n = entry["n"]
            label = f"step {arm}, n=10^{int(round(np.log10(n)))}"
            if not entry["reached"]:
                add(label, median=None, spread_text=f"not reached: {entry['stored']:,} samples when the "
                    f"{entry['budget']:.0f} s build budget ran out", goal_text="≤ 15 us" if n == EVAL_SIZE else "—",
                    verdict_text="misses" if n >= EVAL_SIZE else "—")
                continue
            s = summary(entry["kt_us"])
            medians[n] = s["median"]
            ref = ratio = None
            if "brute_us" in entry:
                b = summary(entry["brute_us"])
                ref = fmt(b["median"], "us")
                ratio = f"{b['median'] / s['median']:.0f}x"
            lo, hi = entry["range"]
            goal = GOALS["step_us_at_1e5"] if n == EVAL_SIZE else None
            how = "each from the same model" if entry.get("restored") else "the model growing"
            add(f"{label} ({entry['block']}-step blocks less one call's fixed cost, {how}, "
                f"n {lo:,}→{hi:,})", s, unit="us", ref=ref,
                ratio=ratio, goal_text="≤ 15 us" if goal else "—", verdict_text=verdict(s["median"], goal))
        small, large = min(SIZES), max(n for n in SIZES if n <= max(args.sizes))
        if small in medians and large in medians and large != small:
            flat = medians[large] / medians[small]
            goal = GOALS["flatness"] if large == max(SIZES) else None
            add(f"flatness {arm}: cost(10^{int(np.log10(large))}) / cost(10^3)", median=flat, unit="x",
                goal_text="≤ 1.5x" if goal else "— (quick)", verdict_text=verdict(flat, goal))
        elif small in medians:
            add(f"flatness {arm}: cost(10^6) / cost(10^3)", median=None,
                spread_text="10^6 not measured", goal_text="≤ 1.5x", verdict_text="misses")
        overhead = summary(sweep["call_overhead_us"])
        add(f"explore(1) call, {arm}, n≈{sweep['call_overhead_n']:,} (fixed cost per call)", overhead,
            unit="us")
    for arm, sweep in results.get("workspace", {}).items():
        sizes = {e["n"]: summary(e["kt_us"]) for e in sweep["sizes"] if e["reached"]}
        small, large = min(SIZES), max(sizes) if sizes else None
        for n in sorted(sizes):
            add(f"step {arm}, n=10^{int(round(np.log10(n)))}, goal_region=workspace", sizes[n], unit="us")
        if small in sizes and large != small:
            judged = large == max(SIZES)
            add(f"flatness {arm}, goal_region=workspace: cost(10^{int(np.log10(large))}) / cost(10^3)",
                median=sizes[large]["median"] / sizes[small]["median"], unit="x",
                goal_text="(box goals are the default)" if judged else "— (quick)")
    for arm in ARMS:
        sweep = results["steps"].get(arm)
        ev = sweep and sweep.get("eval")
        if not ev:
            continue
        s = summary(ev["kt_ms"])
        b = summary(ev["brute_ms"])
        c = summary(ev["ckdtree_ms"])
        label = (f"eval {arm}: {ev['n_points']:,} test points ({ev['spacing'] * 100:.2f} cm grid), "
                 f"model {ev['n_model']:,}")
        add(f"{label} vs numpy brute (timed on {ev['brute_subset']} points, scaled)", s, unit="ms",
            ref=fmt(b["median"], "ms"), ratio=f"{b['median'] / s['median']:.0f}x", goal_text="≤ 10 ms",
            verdict_text=verdict(s["median"], GOALS["eval_ms"]))
        add(f"{label} vs cKDTree built fresh + query (on all CPUs)", s, unit="ms", ref=fmt(c["median"], "ms"),
            ratio=f"{c['median'] / s['median']:.1f}x", goal_text="≤ 10 ms",
            verdict_text=verdict(s["median"], GOALS["eval_ms"]))
        if "one_thread_ms" in ev:
            one = summary(ev["one_thread_ms"])
            add(f"{label}, one thread (KT_THREADS=1; the row above: {ev['threads']} threads)", one,
                unit="ms", ratio=f"{one['median'] / s['median']:.2f}x slower", goal_text="(context)")
        add(f"eval {arm}: {ev['n_points']:,} random reachable points, random order (no locality)",
            summary(ev["scattered_ms"]), unit="ms", goal_text="(stress case)")
        inc = sweep.get("incremental")
        if inc:
            add(f"eval {arm} incremental, as in a run: {inc['points']:,} test points (2 cm grid) after "
                f"{inc['new']} new samples, model ~{inc['n']:,}", summary(inc["ms"]), unit="ms")
    for arm in ARMS:
        sweep = results["steps"].get(arm)
        kinds = sweep and sweep.get("goals")
        if not kinds:
            continue
        near, far = summary(kinds["near"]), summary(kinds["far"])
        add(f"query {arm}, n={kinds['n']:,}: box goals within 1 cm of a sample "
            f"({kinds['near_share']:.0%} of goals)", near, unit="us")
        add(f"query {arm}, n={kinds['n']:,}: box goals farther than 1 cm ({kinds['far_share']:.0%})",
            far, unit="us", ratio=f"{far['median'] / near['median']:.1f}x near")
        if "near_warm" in kinds:
            for kind, cold in (("near", near), ("far", far)):
                warm = summary(kinds[kind + "_warm"])
                add(f"query {arm}, n={kinds['n']:,}: {kind} goals warm (the same {kinds['warm_goals']} "
                    f"again and again: paths in cache)", warm, unit="us",
                    ratio=f"cold {cold['median'] / warm['median']:.1f}x", goal_text="(work vs memory)")
    latency = results.get("latency")
    if latency:
        parts = [f"{fmt(np.median(v), 'ns')} at {mb:g} MB" for mb, v in latency.items()]
        add("memory latency: one dependent load (pointer chase) in a working set of", median=None,
            spread_text=", ".join(parts), goal_text="(context for flatness)")
    small_pages = results.get("latency_small_pages")
    if small_pages:
        parts = [f"{fmt(np.median(v), 'ns')} at {mb:g} MB" for mb, v in small_pages.items()]
        mode = results.get("huge_pages_mode", "unknown")
        add(f"memory latency as above, numpy's huge-page request off (Linux THP mode: {mode}; "
            "4 KB pages unless it is 'always')", median=None, spread_text=", ".join(parts),
            goal_text="(context for flatness)")
    mem = results.get("memory")
    if mem:
        # The build's own peak: ru_maxrss if it rose during the build, else the RSS after it.
        during = mem["peak_mb"] if mem["peak_mb"] > mem["peak_before_mb"] else mem["rss_after_mb"]
        grown = during - mem["rss_before_mb"]
        judged = mem["n"] >= 1_000_000
        how = "explored" if mem["explored"] == mem["n"] else f"{mem['explored']:,} explored, rest uniform"
        add(f"memory three_link, {mem['n']:,} samples ({how}): resident growth while building (peak − before)",
            median=grown, unit="MB", goal_text="≤ 150 MB" if judged else "— (quick)",
            verdict_text=verdict(grown, GOALS["memory_mb"] if judged else None))
        add("memory: process peak RSS (VmHWM; ru_maxrss is inherited from the parent), whole process",
            median=mem["peak_mb"], unit="MB",
            spread_text=f"RSS before build {fmt(mem['rss_before_mb'], 'MB')} (peak so far "
                        f"{fmt(mem['peak_before_mb'], 'MB')}), after {fmt(mem['rss_after_mb'], 'MB')}",
            goal_text="(total incl. interpreter)", verdict_text=verdict(mem["peak_mb"], GOALS["memory_mb"] if judged else None))
        add("memory: model arrays in use (tree, q_, group_, active_)", median=mem["model_mb"],
            unit="MB")
    for item in results.get("runs", []):
        s = summary(item["seconds"])
        long = "200000" in " ".join(item["overrides"])
        add(f"run {item['name']}", s, unit="s", goal_text="seconds (≤ 10 s)" if long else "—",
            verdict_text=verdict(s["median"], GOALS["long_run_s"]) if long else "—")
    rep = results.get("reproduce")
    if rep is not None:
        if not rep.get("available"):
            add("make reproduce (10 seeds, every figure)", median=None, spread_text="not available",
                goal_text="≤ 180 s")
        else:
            add("make reproduce (10 seeds, every figure)", median=rep["seconds"], unit="s",
                spread_text="1 run" + ("" if rep["ok"] else f"; FAILED: {rep['why']}"), goal_text="≤ 180 s",
                verdict_text=verdict(rep["seconds"], GOALS["reproduce_s"]) if rep["ok"] else "misses")
    header = ["measurement", "median", "spread", "reference (brute) median", "ratio ref/kt", "goal", "verdict"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a smoke run of a few seconds (sizes to 10^5)")
    parser.add_argument("--repeats", type=int, default=None, help="repeats per timing (default 5, quick 3)")
    parser.add_argument("--reproduce", action="store_true", help="also time make reproduce OUT=<tmpdir>")
    parser.add_argument("--reproduce-timeout", type=float, default=1800.0)
    parser.add_argument("--block", type=int, default=2000, help="steps per timed block (at most)")
    parser.add_argument("--build-budget", type=float, default=None,
                        help="seconds to fill the models of one arm (default 45, quick 10)")
    parser.add_argument("--memory-budget", type=float, default=None,
                        help="seconds of exploration for the memory model before the rest is filled "
                             "with uniform commands (default 30, quick 10)")
    parser.add_argument("--no-runs", action="store_true", help="skip the full kt.experiment.run timings")
    parser.add_argument("--json", type=Path, help="also write every raw timing to this file")
    parser.add_argument("--_memory-worker", type=int, dest="memory_worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.memory_worker:
        print(json.dumps(memory_worker(args.memory_worker, args.build_budget or 30.0)))
        return 0

    repeats = args.repeats or (3 if args.quick else 5)
    args.sizes = SIZES[:3] if args.quick else SIZES
    budget = args.build_budget or (10.0 if args.quick else 45.0)
    memory_budget = args.memory_budget or (10.0 if args.quick else 30.0)
    block = min(args.block, 500) if args.quick else args.block
    brute = {n: s for n, s in BRUTE_STEPS.items() if not args.quick or n <= 10_000}
    log = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731 (progress to stderr)
    started = time.perf_counter()
    results = {"args": {k: str(v) for k, v in vars(args).items()}, "steps": {}}

    log("warm-up (numba loads or compiles; not timed)")
    from kt.evaluate import reaching_errors

    for arm_name in ARMS:
        arm, model, explorer, _ = make_explorer(arm_name, 99)
        explorer.explore(3000)
        reaching_errors(arm, model, arm.forward(arm.sample_joints(100, np.random.default_rng(0))))
        explorer.explore(1)
    log("per-step cost, brute-force reference, evaluation")
    for arm_name in ARMS:
        results["steps"][arm_name] = step_sweep(arm_name, args.sizes, repeats, block, brute, budget,
                                                EVAL_POINTS, 100 if args.quick else 500, log=log)
    log("per-step cost with goals inside the reachable workspace (explorer.goal_region=workspace)")
    results["workspace"] = {}
    for arm_name in ARMS:
        sweep = step_sweep(arm_name, (min(args.sizes), max(args.sizes)), repeats, block, {}, budget,
                           0, 0, log=log, overrides=("explorer.goal_region=workspace",),
                           by_goal_kind=False)
        results["workspace"][arm_name] = sweep
    log("memory latency (pointer chase)")
    results["latency"] = memory_latency()
    results["latency_small_pages"] = memory_latency(huge_pages=False)
    results["huge_pages_mode"] = huge_pages_mode()
    log("memory (fresh subprocess)")
    results["memory"] = memory_measure(100_000 if args.quick else 1_000_000, memory_budget, log=log)
    if not args.no_runs:
        log("full runs")
        specs = [("two_link default (LPA@180, 1000 s)", [], 1 if args.quick else repeats),
                 ("three_link LPA@900, 5000 s", robot_overrides("three_link"), 1 if args.quick else 3),
                 ("three_link LPA@900, 5000 s, its map fit memoised (a sweep's next condition of the seed)",
                  robot_overrides("three_link"), 1 if args.quick else 3, True)]
        if not args.quick:
            long = robot_overrides("three_link") + ["schedule.duration=200000", "transfer=none"]
            specs.append(("three_link 200000 s, transfer=none, eval_every=20000",
                          long + ["schedule.eval_every=20000"], 2))
            specs.append(("three_link 200000 s, transfer=none, default eval_every=60 (3335 evaluations)",
                          long, 1))
        results["runs"] = full_runs(specs, log=log)
    if args.reproduce:
        log("make reproduce (this takes a while)")
        results["reproduce"] = reproduce_measure(args.reproduce_timeout, log=log)

    print(machine_line())
    print()
    print("\n".join(build_table(results, args)))
    print()
    print(f"ratio = reference median / kt median, both measured in this run; per-step medians over "
          f"{repeats} repeats; bench wall {time.perf_counter() - started:.0f} s")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
