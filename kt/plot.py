"""``kt-plot``: figures and the markdown report from every ``results.csv`` under some directories.

The only module that imports matplotlib. Figures are drawn on ``matplotlib.figure.Figure``
objects with the Agg canvas (no pyplot, no global state) and written atomically as PNG and PDF
to ``OUT/figures/``; the report (``kt.report.build_report``) goes to ``OUT/report.md``.

| figure file | experiment | content |
|---|---|---|
| ``fig2_task_spaces`` | (robot two_link) | reachable positions of source and target |
| ``fig4a_task_spaces`` | (robot three_link) | the same for the three-link pair |
| ``fig3a`` / ``fig3b`` | fig3a / fig3b | learning curves, PA / LPA transfer at 60..240 s |
| ``fig4b`` | fig4 | learning curves, LPA transfer at 900 s |
| ``fig5a`` | fig5 | learning curves per ground-truth threshold |
| ``fig5b`` | fig5 | reaching rate against threshold at 20..100 % of the duration |
| ``negative_transfer`` | negative_transfer | learning curves of every remedy |
| ``EXPERIMENT_ROBOT`` | any other, or a paper preset on another robot | learning curves |
| ``task_spaces_ROBOT`` | (any other robot) | task spaces of the arms its runs recorded |
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import re
import sys
import tempfile
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from kt import report
from kt.results import META_NAME, RESULTS_NAME, ResultsError, find_results, load_all
from kt.threads import usable_cores

FORMATS = ("png", "pdf")
PROTECTED_NAMES = (RESULTS_NAME, META_NAME)
TASK_SPACE_FIGURES = {"two_link": "fig2_task_spaces", "three_link": "fig4a_task_spaces"}
_BAND = "band: ±1 s.d."


def _file_mode() -> int:
    """Permissions of a newly created file under the current umask (mkstemp would give 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


class _Refused(Exception):
    """kt-plot will not write where asked (it would overwrite an input)."""


# --------------------------------------------------------------------------- figures


def _new_figure(width=7.0, height=4.5) -> Figure:
    figure = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def task_space_figure(pair, title: str, n: int = 6000, seed: int = 0) -> Figure:
    """Scatter of the end-effector positions (m) of ``n`` random commands of source and target."""
    rng = np.random.default_rng(seed)
    figure = _new_figure(5.5, 5.0)
    ax = figure.add_subplot()
    arms = ((pair.source, "source", "tab:blue"), (pair.target, "target", "tab:orange"))
    for arm, name, color in (a for a in arms if a[0] is not None):  # target only: see _other_task_spaces
        x = arm.forward(arm.sample_joints(n, rng))
        lengths = ", ".join(f"{length:g}" for length in arm.lengths)
        ax.scatter(x[:, 0], x[:, 1], s=2, alpha=0.25, color=color, linewidths=0,
                   rasterized=True, label=f"{name} (links {lengths} m)")
    ax.plot([0], [0], "k+", markersize=8)  # the base
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}\n(end-effector positions of {n} random commands, base at +)",
                 fontsize="medium")
    ax.grid(alpha=0.3)
    legend = figure.legend(loc="outside lower center", ncols=2, markerscale=4, fontsize="small")
    for handle in getattr(legend, "legend_handles", getattr(legend, "legendHandles", [])):
        handle.set_alpha(1.0)
    return figure


def fig2_task_spaces(pair=None) -> Figure:
    """Fig. 2: task spaces of the two-link robots."""
    pair = pair or _load_pair("two_link")
    return task_space_figure(pair, "Fig. 2: task spaces of the two-link robots")


def fig4a_task_spaces(pair=None) -> Figure:
    """Fig. 4a: task spaces of the three-link robots."""
    pair = pair or _load_pair("three_link")
    return task_space_figure(pair, "Fig. 4a: task spaces of the three-link robots", n=12000)


def _load_pair(name):
    from kt.robots import load_pair

    return load_pair(name)


def _band_title(counts) -> str:
    counts = sorted(set(int(n) for n in counts))
    seeds = f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}–{counts[-1]}"
    return f"mean of {seeds} seed{'' if counts == [1] else 's'}, {_BAND}"


def _sequential_colors(labels, cmap="viridis"):
    from matplotlib import colormaps

    values = np.linspace(0.0, 0.85, max(len(labels), 2))
    return {label: colormaps[cmap](v) for label, v in zip(labels, values)}


def _qualitative_colors(labels):
    from matplotlib import colormaps

    # tab10's colours come round again from the eleventh curve on, each time with another line
    # style (learning_curves). tab20 pairs light and dark shades of one hue, which read as related
    # conditions of a sweep where they were not (a probe).
    palette = colormaps["tab10"].colors
    return {label: palette[i % len(palette)] for i, label in enumerate(labels)}


def learning_curves(frame, experiment, title, robot=None, labels=None, colors=None,
                    styles=None, mark_transfers=True, difference_to=None) -> Figure | None:
    """Reaching rate against exploration time: mean over seeds, band ±1 s.d., one curve per label.

    ``labels`` (default: every label, ordered by ``report.conditions``) picks and orders curves;
    ``scratch`` is black; ``colors``/``styles`` map label -> colour / line style. None when the
    experiment has no rows. ``difference_to`` (a label) adds a panel below: every other label
    but scratch less that one, paired by seed, band ± s.e. (differences the s.d. bands hide).
    """
    table = report.conditions(frame, experiment, robot)
    if table.empty:
        return None
    labels = [lab for lab in (labels or list(table.index)) if lab in table.index]
    others = [lab for lab in labels if lab != report.REFERENCE]
    colors = {**_qualitative_colors(others), **(colors or {}), report.REFERENCE: "black"}
    # Past tab10's 10 colours they come round again: dashed the second time, dotted the third.
    styles = {**{lab: ("-", "--", ":", "-.")[(i // 10) % 4] for i, lab in enumerate(others)},
              **(styles or {})}
    plain = report.curve_stats(frame, experiment, robot)
    stats = _with_transfer_steps(plain, report.before_transfer_stats(frame, experiment, robot))
    counts = [int(table.at[label, "seeds"]) for label in labels]
    fewest = plain.groupby("label")["n"].min()  # a curve's later points over fewer seeds (shorter runs)

    def name(label, n):
        low = int(fewest.get(label, n))
        if low < n:
            return f"{label} (n={low}–{n})"
        return label if n == max(counts) else f"{label} (n={n})"

    names = [name(label, n) for label, n in zip(labels, counts)]
    # Many curves, or long names (variants: 'lpa@180 explorer.k=5'), get the legend beside the axes.
    longest = max(map(len, names), default=0)
    many = len(labels) > 7 or longest > 24
    # Beside the axes the legend needs its names' width: the axes would collapse under long ones.
    # Beyond 16 curves it takes two columns, and the figure grows in height with them.
    columns = 1 if len(labels) <= 16 else 2
    width = 7.0 + (2.5 + 0.075 * max(longest - 24, 0)) * columns if many else 7.0
    paired = difference_to in labels
    figure = _new_figure(width, max(4.8, 0.22 * len(labels) / columns + 1.2) + 2.6 * paired)
    ax, below = (figure.subplots(2, 1, sharex=True, height_ratios=[2, 1]) if paired
                 else (figure.add_subplot(), None))
    for label, name in zip(labels, names):  # "(n=N)": an under-seeded condition; "(n=2–3)": in part
        curve = stats[stats["label"] == label]
        spread = curve["std"].fillna(0.0)
        ax.plot(curve["time"], curve["mean"], color=colors[label], lw=1.8,
                ls=(styles or {}).get(label, "-"), label=name,
                zorder=3 if label == report.REFERENCE else 2)  # scratch seen where all coincide
        ax.fill_between(curve["time"], curve["mean"] - spread, curve["mean"] + spread,
                        color=colors[label], alpha=0.15, linewidth=0)
        at = table.at[label, "transfer_at"]
        if mark_transfers and label != report.REFERENCE and np.isfinite(at):
            ax.axvline(at, color=colors[label], ls=":", lw=1.0, alpha=0.8)
    ax.set_xlim(0, float(stats["time"].max()))
    ax.set_ylim(0, 1)
    (below if paired else ax).set_xlabel("exploration time (s)")
    ax.set_ylabel(f"reaching rate (error ≤ {report.tolerance_text(frame, experiment, robot)})")
    if paired:
        _difference_panel(below, frame, experiment, robot, difference_to,
                          [lab for lab in labels if lab not in (report.REFERENCE, difference_to)],
                          colors, styles or {})
    source = report.source_data_text(frame, experiment, robot)
    ax.set_title(f"{title}\n{source}" if source else title, fontsize="medium")
    ax.grid(alpha=0.3)
    # Inside, where it covers the least of the curves (low curves ended under a fixed lower right).
    where = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), ncols=columns) if many else dict(loc="best")
    units = [text for mark, text in ((r"@\d", "@T: transfer at T s"), (r"thr=\d", "thr in m"))
             if any(re.search(mark, label) for label in labels)]
    ax.legend(title=_band_title(counts) + ("\n" + ", ".join(units) if units else ""),
              fontsize="small", title_fontsize="small", **where)
    return figure


def _difference_panel(ax, frame, experiment, robot, reference, labels, colors, styles):
    """Per label, ``label - reference`` paired by seed over time: mean, band ± s.e."""
    for label in labels:
        curve = report.paired_curve(frame, experiment, label, reference, robot=robot)
        if curve.empty:
            continue
        se = curve["se"].fillna(0.0)
        ax.plot(curve["time"], curve["mean"], color=colors[label], lw=1.5, ls=styles.get(label, "-"))
        ax.fill_between(curve["time"], curve["mean"] - se, curve["mean"] + se, color=colors[label],
                        alpha=0.2, linewidth=0)
    ax.axhline(0.0, color="gray", lw=0.8)
    ax.set_ylabel(f"less {reference}\n(paired, band ± s.e.)", fontsize="small")
    ax.grid(alpha=0.3)


def _with_transfer_steps(stats, before):
    """``curve_stats`` rows in time order, with a row just before each transfer's evaluation for
    the model before it (``before_transfer_stats``), so a curve rises at the transfer time as the
    paper's do ("boosted instantly") instead of sloping from the evaluation before. Only where
    every seed of that evaluation has the value: a mean over other seeds would be a false step."""
    merged = stats.merge(before, on=["label", "time"], how="inner", suffixes=("", "_before"))
    steps = merged[merged["n_before"] == merged["n"]]
    steps = steps.assign(mean=steps["mean_before"], std=steps["std_before"])[stats.columns]
    both = pd.concat([steps.assign(_after=0), stats.assign(_after=1)], ignore_index=True)
    return both.sort_values(["label", "time", "_after"], kind="stable").drop(columns="_after")


def _transfer_curve_figure(frame, experiment, transfer, title) -> Figure | None:
    table = report.conditions(frame, experiment)
    transfers = list(report.transfer_labels(frame, experiment, transfer).values())
    rest = [lab for lab in table.index if lab != report.REFERENCE and lab not in transfers]
    colors = _sequential_colors(transfers, "plasma")
    return learning_curves(frame, experiment, title, labels=[report.REFERENCE, *transfers, *rest],
                           colors=colors)


def fig3a(frame) -> Figure | None:
    """Fig. 3a: two-link learning curves, scratch and PA transfer at 60, 120, 180, 240 s."""
    return _transfer_curve_figure(frame, "fig3a", "pa", "Fig. 3a: two-link robots, PA transfer")


def fig3b(frame) -> Figure | None:
    """Fig. 3b: two-link learning curves, scratch and LPA transfer at 60, 120, 180, 240 s."""
    return _transfer_curve_figure(frame, "fig3b", "lpa", "Fig. 3b: two-link robots, LPA transfer")


def fig4b(frame) -> Figure | None:
    """Fig. 4b: three-link learning curves, scratch and LPA transfer at 900 s."""
    return _transfer_curve_figure(frame, "fig4", "lpa", "Fig. 4b: three-link robots, LPA transfer")


def fig4_uniform(frame) -> Figure | None:
    """Fig. 4b's experiment with uniform source data (the source's whole joint range), where
    kt's LPA extrapolates and the paper's negative transfer appears."""
    return _transfer_curve_figure(frame, "fig4_uniform", "lpa",
                                  "Fig. 4b with uniform source data: three-link robots, LPA transfer")


def fig5a(frame) -> Figure | None:
    """Fig. 5a: three-link learning curves per ground-truth threshold, scratch, unfiltered LPA."""
    thresholds = report.threshold_labels(frame, "fig5")
    unfiltered = list(report.transfer_labels(frame, "fig5", "lpa").values())
    colors = {lab: "tab:red" for lab in unfiltered}
    colors.update(_sequential_colors(list(thresholds.values())))
    styles = {lab: "--" for lab in unfiltered}
    # Neighbouring thresholds' curves lie on one another in like colours: a line style each too.
    styles.update({lab: ("-", "-.", (0, (5, 1)), ":", (0, (3, 1, 1, 1)))[i % 5]
                   for i, lab in enumerate(thresholds.values())})
    return learning_curves(frame, "fig5", "Fig. 5a: three-link robots, LPA with threshold filter",
                           labels=[report.REFERENCE, *unfiltered, *thresholds.values()],
                           colors=colors, styles=styles, mark_transfers=False,
                           difference_to=thresholds.get(0.005))


def fig5b(frame) -> Figure | None:
    """Fig. 5b: reaching rate against threshold (log axis) at 20, 40, 60, 80, 100 % of the
    duration; "none" is unfiltered LPA, dotted lines are scratch at the same time. A panel below
    gives each threshold less the paper's best, 0.005 m, paired by seed (bars ± s.e.)."""
    thresholds = report.threshold_labels(frame, "fig5")
    if not thresholds:
        return None
    unfiltered = list(report.transfer_labels(frame, "fig5", "lpa").values())
    x = np.array(sorted(thresholds))
    x_none = x.max() * 2.0
    best = thresholds.get(0.005)
    figure = _new_figure(7.5, 4.8 + 2.6 * (best is not None))
    ax, below = (figure.subplots(2, 1, sharex=True, height_ratios=[2, 1]) if best is not None
                 else (figure.add_subplot(), None))
    colors = _sequential_colors(list(report.FRACTIONS), "viridis")
    handles = []
    for i, (fraction, time) in enumerate(report.fraction_times(frame, "fig5")):
        color = colors[fraction]
        jitter = 10 ** (0.012 * (i - 2))  # spread the error bars on the log axis
        found = [report.rate_at(frame, "fig5", thresholds[t], time) for t in x]
        keep = [j for j, f in enumerate(found) if f is not None]
        means = np.array([found[j][0] for j in keep])
        sds = np.nan_to_num(np.array([found[j][1] for j in keep]))
        ax.errorbar(x[keep] * jitter, means, yerr=sds, color=color, marker="o", ms=4, capsize=2,
                    lw=1.5)
        if unfiltered and (none := report.rate_at(frame, "fig5", unfiltered[0], time)):
            ax.errorbar([x_none * jitter], [none[0]], yerr=[np.nan_to_num(none[1])], color=color,
                        marker="s", ms=5, capsize=2)
        if scratch := report.rate_at(frame, "fig5", report.REFERENCE, time):
            ax.axhline(scratch[0], color=color, ls=":", lw=1.2)
        if below is not None:  # 0.005 m itself at 0 by definition, "none" apart as above
            for points, style in (([(t, thresholds[t]) for t in x], dict(marker="o", ms=3, lw=1.0)),
                                  ([(x_none, unfiltered[0])] if unfiltered else [],
                                   dict(marker="s", ms=4, ls="none"))):
                pairs = [(t * jitter, report.paired_difference(frame, "fig5", label, time, reference=best))
                         for t, label in points]
                pairs = [(where, p) for where, p in pairs if p is not None]
                if pairs:
                    below.errorbar([w for w, _ in pairs], [p.mean for _, p in pairs],
                                   yerr=[np.nan_to_num(p.se) for _, p in pairs], color=color,
                                   capsize=2, **style)
        label = f"{fraction:.0%} ({time:g} s)"
        handles.append(Line2D([], [], color=color, marker="o", label=label))
    handles += [Line2D([], [], color="gray", marker="o", label="thresholded LPA"),
                Line2D([], [], color="gray", marker="s", ls="none", label="none = unfiltered LPA"),
                Line2D([], [], color="gray", ls=":", label="scratch")]
    ticks = [*x, x_none] if unfiltered else list(x)
    ax.set_xscale("log")
    ax.set_xticks(ticks, [f"{t:g}" for t in x] + (["none"] if unfiltered else []))
    ax.minorticks_off()
    ax.set_ylim(0, 1)
    if below is not None:
        below.axhline(0.0, color="gray", lw=0.8)
        below.set_ylabel(f"less {best}\n(paired, bars ± s.e.)", fontsize="small")
        below.grid(alpha=0.3)
        below.minorticks_off()
    (below if below is not None else ax).set_xlabel("transfer threshold (m, log scale)")
    ax.set_ylabel(f"reaching rate (error ≤ {report.tolerance_text(frame, 'fig5')})")
    source = report.source_data_text(frame, "fig5")
    ax.set_title("Fig. 5b: three-link robots, threshold at fractions of the total time"
                 + (f"\n{source}" if source else ""), fontsize="medium")
    ax.grid(alpha=0.3)
    counts = report.curve_stats(frame, "fig5")["n"]
    title = f"time: {_band_title(counts)}".replace("band", "bars")
    ax.legend(handles=handles, title=title, fontsize="small",
              title_fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return figure


def negative_transfer(frame) -> Figure | None:
    """Learning curves of every label of the negative_transfer experiment."""
    styles = {"lpa@900": "-.", report.ORACLE: "--"}
    return learning_curves(frame, "negative_transfer",
                           "Negative transfer: three-link robots, remedies vs oracle",
                           styles=styles)


def custom_figure(frame, experiment, robot) -> Figure | None:
    """Learning curves of one (experiment, robot) of any experiment without its own figure."""
    return learning_curves(frame, experiment, f"{experiment}: {robot}", robot=robot)


EXPERIMENT_FIGURES = {
    "fig3a": (("fig3a", fig3a),),
    "fig3b": (("fig3b", fig3b),),
    "fig4": (("fig4b", fig4b),),
    "fig4_uniform": (("fig4_uniform_three_link", fig4_uniform),),
    "fig5": (("fig5a", fig5a), ("fig5b", fig5b)),
    "negative_transfer": (("negative_transfer", negative_transfer),),
}


def figure_jobs(frame, all_task_spaces=False) -> list[tuple[str, object]]:
    """``(file stem, zero-argument figure builder)`` for everything the rows call for."""
    robots = set(frame["robot"])
    paper = {"two_link": fig2_task_spaces, "three_link": fig4a_task_spaces}
    jobs = [(TASK_SPACE_FIGURES[r], TASK_SPACE_FIGURES[r], paper[r]) for r in paper
            if all_task_spaces or r in robots]
    for robot in sorted(robots - set(paper)):
        name = f"task_spaces_{robot}"
        jobs.append((_stem(name), name, lambda r=robot: _other_task_spaces(r, frame)))
    paper_frame = report.paper_rows(frame)
    for experiment, robot in report.experiments(frame):
        if experiment in EXPERIMENT_FIGURES and report.PAPER_ROBOTS[experiment] == robot:
            jobs += [(stem, stem, lambda f=function: f(paper_frame))
                     for stem, function in EXPERIMENT_FIGURES[experiment]]
        else:
            name = f"{experiment}_{robot}"
            jobs.append((_stem(name), name, lambda e=experiment, r=robot: custom_figure(frame, e, r)))
    return _apart(jobs)


def _stem(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _apart(jobs: list[tuple[str, str, object]]) -> list[tuple[str, object]]:
    """``(stem, builder)`` from ``(stem, name, builder)``: stems that two names share (ignoring
    case, for case-blind file systems) get a short hash of their name ('arm/v2' and 'arm v2'
    both gave custom_arm_v2, and one figure overwrote the other)."""
    import hashlib
    from collections import Counter

    shared = Counter(stem.lower() for stem, _, _ in jobs)
    kept = set()  # per shared stem, the one name that needed no change keeps it
    out = []
    for stem, name, build in jobs:
        if shared[stem.lower()] > 1 and (stem != name or stem.lower() in kept):
            stem = f"{stem}_{hashlib.sha1(name.encode()).hexdigest()[:6]}"
        elif shared[stem.lower()] > 1:
            kept.add(stem.lower())
        out.append((stem, build))
    return out


def _recorded_pairs(frame, robot: str, sides=("source", "target")) -> list:
    """The arms the runs of ``robot`` recorded in their results.json, most files first:
    ``[(pair, files), ...]``, each pair with the arms of ``sides`` (runs without transfer record
    no source arm: they count only for ``sides=("target",)``; the other side is then None)."""
    from kt.robots import PlanarArm

    if "settings" not in frame.columns:
        return []
    keys = [f"robot.{side}.{key}" for side in sides for key in ("lengths", "joint_limits")]
    files = frame[frame["robot"] == robot].drop_duplicates("source_file")
    counts = {}
    for text in files["settings"].fillna(""):
        try:
            recorded = json.loads(text) if text else {}
            arms = tuple(json.dumps(recorded[key]) for key in keys)
        except (ValueError, KeyError, TypeError):
            continue
        counts[arms] = counts.get(arms, 0) + 1
    pairs = []
    for arms, n in sorted(counts.items(), key=lambda item: -item[1]):
        values = [json.loads(v) for v in arms]
        try:
            made = {side: PlanarArm(values[2 * i], values[2 * i + 1]) for i, side in enumerate(sides)}
        except ValueError:  # a hand-edited results.json
            continue
        pairs.append((SimpleNamespace(source=made.get("source"), target=made.get("target")), n))
    return pairs


def _other_task_spaces(robot: str, frame=None) -> Figure | None:
    """Task spaces of a robot pair the paper does not have: the arms its runs recorded (robots
    defined on the command line have no file), else ``conf/robot/ROBOT.yaml``, else the target
    arm alone (runs without transfer record no source); None (with a warning) if none is there."""
    pairs, what = (_recorded_pairs(frame, robot) if frame is not None else []), "arm pairs"
    if not pairs:
        try:
            return task_space_figure(_load_pair(robot), f"Task spaces of the {robot} robots")
        except ValueError as error:
            pairs, what = (_recorded_pairs(frame, robot, sides=("target",)) if frame is not None
                           else []), "target arms"
            if not pairs:
                _say(f"warning: no task-space figure for robot {robot!r}: {error}")
                return None
    if len(pairs) > 1:
        _say(f"warning: the runs of robot {robot!r} recorded {len(pairs)} different {what}; "
             f"task_spaces_{robot} shows the one of the most runs ({pairs[0][1]} results file(s))")
    elif what == "arm pairs" and frame is not None and len(
            targets := _recorded_pairs(frame, robot, sides=("target",))) > 1:
        # Scratch runs record no source arm: a target of theirs alone was not counted above.
        _say(f"warning: the runs of robot {robot!r} recorded {len(targets)} different target arms; "
             f"task_spaces_{robot} shows the one of its transfer runs ({pairs[0][1]} results file(s))")
    pair = pairs[0][0]
    title = (f"Task spaces of the {robot} robots" if pair.source is not None
             else f"Task space of the {robot} target (its runs record no source)")
    return task_space_figure(pair, title)


# --------------------------------------------------------------------------- writing


def _check_target(path: Path, inputs: set[Path]) -> None:
    if path.name in PROTECTED_NAMES or path.resolve() in inputs:
        raise _Refused(f"refusing to write {path}: it is (or would be) a results file; "
                       "choose another --out directory")


def _atomic_write(path: Path, write, inputs: set[Path]) -> None:
    """Write via ``write(temp_path)`` into the target's directory, then rename over ``path``."""
    _check_target(path, inputs)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, _file_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save_figure(figure: Figure, directory: Path, stem: str, inputs=frozenset()) -> list[Path]:
    """Write ``figure`` as ``directory/stem.png`` and ``.pdf`` atomically; return the paths."""
    paths, directory = [], Path(directory)
    for fmt in FORMATS:
        path = directory / f"{stem}.{fmt}"
        _atomic_write(path, lambda tmp, f=fmt: figure.savefig(tmp, format=f, dpi=150), set(inputs))
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- command line


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kt-plot",
        description="Find every results.csv under the directories; write figures (PNG, PDF) to "
                    "OUT/figures/ and the markdown report to OUT/report.md.")
    parser.add_argument("dirs", nargs="*", default=["outputs"], metavar="DIR",
                        help="directories (or results.csv files) to search (default: outputs)")
    parser.add_argument("--out", default="outputs", metavar="DIR",
                        help="where figures/ and report.md go (default: outputs)")
    parser.add_argument("--jobs", type=int, default=usable_cores(), metavar="N",
                        help="processes reading the results files and drawing the figures (default: "
                             "the CPUs this process may use)")
    parser.add_argument("--all-task-spaces", action="store_true",
                        help="draw the task spaces of both robot pairs, not only those in the data")
    return parser


_DRAWING: tuple = ()  # (jobs, folder, inputs) of _draw_all, for the processes it forks


def _draw_all(jobs, folder: Path, inputs, workers: int) -> list[tuple[list[str], str | None, str | None]]:
    """Draw and save each ``(stem, build)`` of ``jobs``: ``(file names written, refusal, error)``
    per job, in order; in one process none after a refusal. With ``workers`` > 1 (Linux) the
    figures are drawn in that many forked processes, which see the jobs' rows without copying
    them: drawing and saving (PNG and PDF) was half of kt-plot's time over `make reproduce`'s runs."""
    global _DRAWING
    if workers < 2 or len(jobs) < 2 or sys.platform != "linux":
        drawn = []
        for index in range(len(jobs)):
            drawn.append(_draw(index, (jobs, folder, inputs)))
            if drawn[-1][1]:  # refused: draw no more
                break
        return drawn
    _DRAWING = (jobs, folder, inputs)
    try:
        with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=multiprocessing.get_context("fork")) as pool:
            return list(pool.map(_draw, range(len(jobs))))
    finally:
        _DRAWING = ()


def _draw(index: int, drawing=None) -> tuple[list[str], str | None, str | None]:
    jobs, folder, inputs = drawing or _DRAWING
    stem, build = jobs[index]
    try:
        # Labels and names are the user's text: a '$' in one is a dollar, not mathtext
        # ('$x^$' failed the whole figure with a parse error).
        with rc_context({"text.parse_math": False}):
            figure = build()
            if figure is None:
                return [], None, None
            return [p.name for p in save_figure(figure, folder, stem, inputs)], None, None
    except _Refused as error:
        return [], str(error), None
    except Exception as error:  # noqa: BLE001 - one broken figure must not cost the report
        return [], None, f"could not draw {stem}: {type(error).__name__}: {error}"


def _say(message: str) -> None:
    print(f"kt-plot: {message}", file=sys.stderr)


def _load(dirs, workers: int = 1) -> tuple[object, list[str]]:
    """Rows of every usable file and the messages naming the unusable ones."""
    present = [d for d in dirs if Path(d).exists()]
    if not present:
        raise ResultsError(f"none of the directories {', '.join(map(str, dirs))} exists")
    missing = sorted(set(dirs) - set(present))
    if missing:  # a mistyped directory would silently drop its runs from the figures
        raise ResultsError(f"no such directory: {', '.join(map(str, missing))} (the others given "
                           f"exist: {', '.join(map(str, present))})")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            frame = load_all(present, workers)
        finally:  # name the unusable files even when none is usable
            skipped = [str(w.message) for w in caught]
            for message in skipped:
                _say(f"warning: {message}")
    return frame, skipped


def main(argv=None) -> int:
    """``kt-plot [DIR ...] [--out DIR]``; returns the exit code (0 ok, 1 a figure failed, 2 no
    usable data or a refused output)."""
    args = _parser().parse_args(argv)
    if not args.out.strip() or any(not d.strip() for d in args.dirs):  # Path('') is the current folder
        _say("error: an empty folder name is not allowed: give --out DIR and each DIR as a path "
             "(. for the current folder)")
        return 2
    if args.jobs < 1:
        _say(f"error: --jobs {args.jobs} is not allowed: give a number of processes, 1 or more")
        return 2
    out = Path(args.out)
    try:
        inputs = {p.resolve() for p in find_results([d for d in args.dirs if Path(d).exists()])}
        if out.is_file() or out.name in PROTECTED_NAMES or out.resolve() in inputs:
            raise _Refused(f"refusing --out {out}: it is a file (maybe an input results file), "
                           "not a directory for figures/ and report.md")
        if (out / "figures").exists() and not (out / "figures").is_dir():  # one error per figure
            raise _Refused(f"refusing --out {out}: {out / 'figures'} is a file, not the folder "
                           "for the figures")
        _check_target(out / "report.md", inputs)
        loaded, skipped = _load(args.dirs, args.jobs)
    except (ResultsError, _Refused) as error:
        _say(f"error: {error}")
        return 2
    try:  # before drawing: an unwritable --out is one sentence, not one error per figure
        (out / "figures").mkdir(parents=True, exist_ok=True)
        for folder in (out, out / "figures"):  # existing but read-only: mkdir says nothing
            tempfile.TemporaryFile(dir=folder).close()
    except OSError as error:
        _say(f"error: cannot write into --out {out}: {error.strerror or error}; give a folder "
             "this user can create or write into")
        return 2
    frame, notes = prepared = report.prepare(loaded)
    for note in notes:
        _say(f"warning: {note}")
    for experiment, label, n, most in report.under_seeded(frame):
        _say(f"warning: partial sweep: {experiment} / {label} has {n} seed(s), fewer than the "
             f"{most} of the most-seeded condition; plotting what is there")
    written, failed = [], 0
    for names, refused, error in _draw_all(figure_jobs(frame, args.all_task_spaces), out / "figures",
                                           inputs, args.jobs):
        if refused:
            _say(f"error: {refused}")
            return 2
        if error:  # one broken figure must not cost the report
            _say(f"error: {error}")
            failed += 1
        written += names
    text = report.build_report(loaded, skipped=skipped, figures=written, prepared=prepared)
    try:
        _atomic_write(out / "report.md", lambda tmp: Path(tmp).write_text(text + "\n"), inputs)
    except _Refused as error:
        _say(f"error: {error}")
        return 2
    except OSError as error:  # a folder named report.md, a read-only --out
        _say(f"error: cannot write {out / 'report.md'}: {error.strerror or error}")
        return 2
    older = sorted(p.name for p in (out / "figures").glob("*") if p.suffix in (".png", ".pdf")
                   and p.name not in written) if (out / "figures").is_dir() else []
    if older:  # an earlier kt-plot's figures of other data would pass for this run's
        _say(f"warning: {out / 'figures'} also holds {len(older)} figure file(s) this run did not "
             f"write (an earlier kt-plot's?): {', '.join(older)}")
    print(f"kt-plot: read {loaded['source_file'].nunique()} results file(s), skipped "
          f"{len(skipped)}; wrote {len(written)} figure file(s) to {out / 'figures'} and "
          f"{out / 'report.md'}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
