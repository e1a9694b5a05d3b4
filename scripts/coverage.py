"""Why LPA's transfer accuracy depends on where the source data lies (issue 3's diagnosis).

For each source-data choice, 10 seeds of guided exploration up to the transfer time, then the
transfer as kt-run does it; prints (1) the accuracy at 1 mm ... 5 cm, the number of LPA clusters
K, (2) the accuracy binned by the distance (in joint space, as a fraction of each joint's range)
from a transferred command to the nearest correspondence, and writes a figure of the transfer
error over the target's workspace.

    python scripts/coverage.py [--robot three_link] [--seeds 10] [--out outputs]
"""

from __future__ import annotations

import argparse
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_module
from scipy.spatial import cKDTree

from kt.config import register_schemas, settings_from_config
from kt.experiment import map_source_data
from kt.explore import GoalBabbling
from kt.models import NearestNeighbourInverse

TOLERANCES = (0.001, 0.005, 0.01, 0.02, 0.05)
BINS = (0.0, 0.02, 0.05, 0.1, 0.2, 1.0)


def _one(job):
    robot, choice, seed = job
    warnings.filterwarnings("ignore")
    register_schemas()
    schedule = "three_link" if robot == "three_link" else "two_link"
    with initialize_config_module("kt.conf", version_base="1.3"):
        cfg = compose("config", overrides=[f"robot={robot}", f"schedule={schedule}",
                                           f"transfer.source_data={choice}", f"seed={seed}"])
    settings = settings_from_config(cfg)
    pair = settings.robot.pair()
    explorer_rng, transfer_rng = np.random.default_rng(np.random.SeedSequence(seed)).spawn(2)
    model = NearestNeighbourInverse(k=settings.explorer.k)
    GoalBabbling.create(pair.target, model, explorer_rng, noise=settings.explorer.noise).explore(
        round(settings.schedule.transfer_at * settings.explorer.rate))
    q_t, x_t, _ = model.samples()
    mapped = map_source_data(pair, model, settings, transfer_rng)  # as kt-run's transfer does
    limits = pair.target.limits_array
    scale = limits[:, 1] - limits[:, 0]
    distance = cKDTree(q_t / scale).query(mapped.q_s / scale)[0]
    return mapped.errors, distance, mapped.x_hat, x_t, mapped.domain_map.n_components_


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default="three_link")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--choices", nargs="+", default=["correspondence", "uniform", "babbling"])
    parser.add_argument("--out", default="outputs")
    args = parser.parse_args(argv)
    jobs = [(args.robot, c, s) for c in args.choices for s in range(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = dict(zip(jobs, pool.map(_one, jobs)))
    print(f"## {args.robot}: transfer accuracy by source data ({args.seeds} seeds, mean ± s.d.)\n")
    print("| source data | K | " + " | ".join(f"within {t * 1000:g} mm" for t in TOLERANCES) + " |")
    print("|---|---|" + "---|" * len(TOLERANCES))
    for choice in args.choices:
        runs = [results[(args.robot, choice, s)] for s in range(args.seeds)]
        ks = np.array([r[4] for r in runs])
        cells = []
        for tol in TOLERANCES:
            acc = np.array([np.mean(r[0] <= tol) for r in runs]) * 100
            spread = f" ± {acc.std(ddof=1):.1f}" if len(acc) > 1 else ""  # no s.d. of one seed
            cells.append(f"{acc.mean():.1f}{spread} %")
        print(f"| {choice} | {ks.mean():.0f} | " + " | ".join(cells) + " |")
    print("\n## accuracy within 1 cm by distance to the nearest correspondence "
          "(joint space, fraction of each joint's range)\n")
    print("| source data | " + " | ".join(f"[{a:g}, {b:g})" for a, b in zip(BINS, BINS[1:])) + " |")
    print("|---|" + "---|" * (len(BINS) - 1))
    for choice in args.choices:
        errors = np.concatenate([results[(args.robot, choice, s)][0] for s in range(args.seeds)])
        distance = np.concatenate([results[(args.robot, choice, s)][1] for s in range(args.seeds)])
        cells = []
        for a, b in zip(BINS, BINS[1:]):
            inside = (distance >= a) & (distance < b)
            share = inside.mean() * 100
            accuracy = f"{np.mean(errors[inside] <= 0.01) * 100:.0f} %" if inside.any() else "—"
            cells.append(f"{accuracy} of {share:.0f} %")
        print(f"| {choice} | " + " | ".join(cells) + " |")
    _figure(results, args, Path(args.out))


def _figure(results, args, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # One scale for every panel; each point at its mapped position x_hat, where the model files
    # the sample (an inaccurate map can put it beyond the target's reach); the correspondences
    # beneath, so they hide none of the points.
    fig, axes = plt.subplots(1, len(args.choices), figsize=(5 * len(args.choices), 4.6),
                             squeeze=False, constrained_layout=True, sharex=True, sharey=True)
    for ax, choice in zip(axes[0], args.choices):
        errors, _, x_hat, x_t, _ = results[(args.robot, choice, 0)]
        order = np.argsort(errors)
        ax.scatter(x_t[:, 0], x_t[:, 1], s=1, c="red", alpha=0.5, label="correspondences", zorder=1)
        art = ax.scatter(x_hat[order, 0], x_hat[order, 1], c=np.clip(errors[order], 1e-4, 0.1),
                         s=3, cmap="viridis", norm=matplotlib.colors.LogNorm(1e-4, 0.1), zorder=2)
        ax.set_title(f"source data: {choice} (seed 0)\nwithin 1 cm: {np.mean(errors <= 0.01):.0%}")
        ax.set_aspect("equal")
        ax.set_xlabel("mapped x (m)")
        ax.set_ylabel("mapped y (m)")
        ax.legend(loc="lower left", fontsize=8, markerscale=4)
    fig.colorbar(art, ax=axes[0].tolist(), extend="both",
                 label="transfer error (m), log scale")
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"transfer_error_{args.robot}.png"
    fig.savefig(path, dpi=110)
    print(f"\nfigure: {path}")


if __name__ == "__main__":
    main()
