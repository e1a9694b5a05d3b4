"""Sensitivity of the explorer's open choices (k, exploratory noise): a markdown table.

For every (k, noise) pair, 10 seeds of the two-link robots: the scratch reaching rate at 1000 s,
and LPA transfer at 180 s (its reaching rate at 180 s and its transfer accuracy at 0.01 m).
Everything else is the default config. Usage:

    python scripts/sensitivity.py [--seeds 10] [--jobs 2] [--k 1 3 5 10] [--noise 0.02 0.05 0.1 0.2]
"""

from __future__ import annotations

import argparse
import itertools
import warnings
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from hydra import compose, initialize_config_module

from kt.config import register_schemas, settings_from_config
from kt.experiment import run


def _settings(overrides):
    register_schemas()
    with initialize_config_module("kt.conf", version_base="1.3"):
        return settings_from_config(compose("config", overrides=overrides))


def _one(overrides):
    warnings.filterwarnings("ignore")
    return run(_settings(overrides))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--k", type=int, nargs="+", default=[1, 3, 5, 10])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.02, 0.05, 0.1, 0.2])
    parser.add_argument("--robot", default="two_link")
    args = parser.parse_args(argv)
    schedule = "three_link" if args.robot == "three_link" else "two_link"
    transfer_at = 900 if schedule == "three_link" else 180
    jobs = []
    for k, noise, method, seed in itertools.product(args.k, args.noise, ("none", "lpa"), range(args.seeds)):
        jobs.append([f"robot={args.robot}", f"schedule={schedule}", f"explorer.k={k}",
                     f"explorer.noise={noise}", f"transfer={method}", f"seed={seed}"])
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(_one, jobs, chunksize=4))
    table = {}
    for overrides, rows in zip(jobs, results):
        k, noise, method = overrides[2].split("=")[1], overrides[3].split("=")[1], overrides[4].split("=")[1]
        table.setdefault((k, noise, method), []).append(rows)
    print(f"| k | noise | scratch rate at end | lpa@{transfer_at} rate at {transfer_at} s | "
          f"scratch rate at {transfer_at} s | LPA transfer accuracy |")
    print("|---|---|---|---|---|---|")
    for k, noise in itertools.product(args.k, args.noise):
        scratch = table[(str(k), str(noise), "none")]
        lpa = table[(str(k), str(noise), "lpa")]
        at = [r["time"] for r in scratch[0]].index(transfer_at)
        end = np.array([rows[-1]["reaching_rate"] for rows in scratch])
        lift = np.array([rows[at]["reaching_rate"] for rows in lpa])
        base = np.array([rows[at]["reaching_rate"] for rows in scratch])
        acc = np.array([rows[-1]["transfer_accuracy"] for rows in lpa])
        fmt = lambda a: f"{a.mean():.3f} ± {a.std(ddof=1):.3f}"
        print(f"| {k} | {noise} | {fmt(end)} | {fmt(lift)} | {fmt(base)} | {fmt(acc)} |")


if __name__ == "__main__":
    main()
