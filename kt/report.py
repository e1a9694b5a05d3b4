"""The markdown report and claims check, computed from ``results.csv`` rows.

Pure pandas/numpy (no plotting, no file I/O): ``kt.plot`` reads the files with
``kt.results.load_all``, calls :func:`build_report` and writes the text.

Conventions used by every number here:

- a *condition* is one ``(experiment, robot, label)``; its seeds are its independent runs;
- curves are the mean over seeds, spread is the sample standard deviation (``ddof=1``);
- a difference between a transfer condition and ``scratch`` is *paired by seed* (same seed,
  same random numbers before the transfer): the mean of the per-seed differences and its
  standard error ``s.d.(differences) / sqrt(n)``;
- "at time t" means the latest evaluation at or before ``t``; "at the transfer" means the first
  evaluation at or after the transfer time (an evaluation at the transfer time sees the model
  after the transfer, INTERFACE.md);
- transfer accuracy and reuse fraction are one number per run (constant after the transfer):
  the per-seed mean of the non-empty values.
"""

from __future__ import annotations

import functools
import json
import math
import re
import weakref
from dataclasses import dataclass

import numpy as np
import pandas as pd

REFERENCE = "scratch"
ORACLE = "lpa@900 thr=0.005"  # the paper's ground-truth filter at its best threshold (Fig. 5)
FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)  # Fig. 5b: fractions of the total time
NEGATIVE_TRANSFER_TIMES = (1800.0, 3000.0, 5000.0)
PAPER_REUSE = {0.001: 0.321, 0.005: 0.826, 0.01: 0.9275, 0.02: 0.9825, 0.05: 0.9979}
PAPER_ACCURACY_THREE_LINK = 0.9275
ACCURACY_AIM = 0.95  # the project's aim for LPA transfer accuracy at 0.01 m
ACCURACY_TOLERANCE = 0.025  # "about 92.75 %": within 2.5 percentage points
REUSE_TOLERANCE = 0.05  # reuse fractions match the paper within 5 percentage points
LIFT_TARGET = 0.15  # issue target: LPA at 180 s lifts the rate at 180 s by >= 0.15
TIE_SE = 2  # claim l: a threshold within 2 paired s.e. of the best is tied with it
SLIGHT = 0.5  # claims e' and o: "only a slight boost" / "small improvement" read as at most half the other lift
KEEP_ORACLE_LIFT = 0.8  # negative-transfer criterion 1: keep >= 80 % of the oracle's lift
MAX_DIP = 0.01  # negative-transfer criterion 2: never more than 0.01 below scratch

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
MISSING = "not measured (data missing)"

EXPECTED_LABELS = {
    "fig3a": ["scratch", "pa@60", "pa@120", "pa@180", "pa@240"],
    "fig3b": ["scratch", "lpa@60", "lpa@120", "lpa@180", "lpa@240"],
    "fig4": ["scratch", "lpa@900"],
    "fig5": ["scratch", "lpa@900"] + [f"lpa@900 thr={t:g}" for t in PAPER_REUSE],
    "negative_transfer": ["scratch", "lpa@900", ORACLE],
}

# The robot pair of each paper experiment (its preset's ``override /robot``): the paper's figures
# and claims use only the rows of that pair; runs of the preset on other robots are reported and
# drawn as an experiment of their own (``paper_rows``).
PAPER_ROBOTS = {"fig3a": "two_link", "fig3b": "two_link", "fig4": "three_link",
                "fig4_uniform": "three_link", "fig5": "three_link", "negative_transfer": "three_link"}

PAPER_TOLERANCE = 0.01  # m: the paper's reaching tolerance and transfer-accuracy tolerance

_KEY = ["experiment", "robot", "label", "seed", "time"]
_TOL = 1e-6


@dataclass(frozen=True)
class Paired:
    """A paired-by-seed difference ``label - reference`` at one evaluation time (seconds)."""

    mean: float
    se: float  # NaN with a single seed
    n: int
    time: float

    @property
    def se_or_zero(self) -> float:
        return 0.0 if math.isnan(self.se) else self.se


@dataclass(frozen=True)
class Claim:
    """One row of a claims-check table."""

    key: str
    claim: str
    paper: str
    measured: str
    verdict: str


class _Missing(Exception):
    """The data a claim needs is absent; the message says what is missing."""


# --------------------------------------------------------------------------- data helpers


def prepare(frame: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Normalise loaded rows; return them with notes about anything changed.

    Empty ``experiment`` becomes ``custom``, empty ``robot`` ``unknown``, empty ``transfer``
    ``none``. Rows repeating an ``(experiment, robot, label, seed, time)`` (the same run found in
    two directories) keep the last file in path order. Idempotent.
    """
    frame = frame.copy()
    for column, default in (("experiment", "custom"), ("robot", "unknown"), ("transfer", "none")):
        values = frame[column].astype("string").str.strip()
        frame[column] = values.mask(values.isna() | (values == ""), default).astype(str)
    frame["label"] = frame["label"].astype(str).str.strip()
    if "source_file" not in frame.columns:
        frame["source_file"] = "<memory>"
    notes = []
    frame = _separate_configurations(frame, notes)
    _note_unnamed_differences(frame, notes)
    frame["tolerance"] = _recorded_tolerance(frame)
    off = frame[frame["experiment"].isin(list(PAPER_ROBOTS)) & frame["tolerance"].notna()
                & (frame["tolerance"] != PAPER_TOLERANCE)]
    for (experiment, tolerance), _ in off.groupby(["experiment", "tolerance"]):
        notes.append(f"{experiment} holds runs with evaluation.tolerance={tolerance:g} m: the claims "
                     f"leave them out (the paper's numbers are at {PAPER_TOLERANCE:g} m)")
    for (experiment, robot), _ in frame.groupby(["experiment", "robot"]):
        if PAPER_ROBOTS.get(experiment, robot) != robot:
            notes.append(f"{experiment} holds runs of robot {robot}: they have a table and a figure "
                         f"of their own ({experiment}_{robot}), and the paper's figures and claims "
                         f"for {experiment} use only its {PAPER_ROBOTS[experiment]} runs")
    # A rerun skips finished jobs after kt's code, or that of a class of one's own, changed.
    for column, whose in (("kt_sources", "kt's code (results.json kt.sources)"),
                          ("kt_classes", "its classes of one's own (results.json kt.classes)")):
        if column not in frame.columns:
            continue
        for (experiment, label), group in frame.groupby(["experiment", "label"]):
            versions = set(group[column].fillna("")) - {""}
            if len(versions) > 1:
                notes.append(f"{experiment} / {label} holds runs written by {len(versions)} versions "
                             f"of {whose}: kt-run skips a finished job after the code changes, so "
                             "if a change altered results, rerun the label in a fresh folder")
    frame = frame.sort_values("source_file", kind="stable")
    repeated = frame.duplicated(_KEY, keep="last")
    if repeated.any():
        twice = frame[repeated]
        labels = sorted(set(twice["experiment"] + " / " + twice["label"]))
        # The same run found twice gives equal rows; unequal ones are different runs (another
        # config under the same label, or other code): name the files, the report mixes them.
        copies = frame[frame.duplicated(_KEY, keep=False)]
        differing = copies.groupby(_KEY)[["reaching_rate", "mean_error"]].nunique(dropna=False).max(axis=1) > 1
        same = ("" if differing.any() else ", all equal (the same run twice, such as the identical "
                "scratch job a sweep over transfer times makes for each): each counts once")
        notes.append(
            f"{int(repeated.sum())} evaluation row(s) appear in more than one results file "
            f"({', '.join(labels)}){same}; kept the rows of the file whose path sorts last, whatever "
            "the order kt-plot was given the folders in"
        )
        if differing.any():
            keys = differing[differing].index
            files = sorted(set(copies.set_index(_KEY).loc[keys, "source_file"]))
            notes.append(
                f"{int(differing.sum())} of them differ between the files, so they are not the "
                f"same run (another configuration under the same label?): {', '.join(files)}"
            )
        frame = frame[~repeated]
    return frame.sort_values(_KEY).reset_index(drop=True), notes


# Recorded settings that do not make another configuration (see _separate_configurations).
SAME_CURVE_KEYS = frozenset({"schedule.duration"})
# Keys a run records only when set away from their default: a run without one has the default
# (results.json of a run with kt's nearest-neighbour model holds no explorer.model_class).
UNRECORDED_DEFAULTS = {"explorer.model_class": None}
_CLASS_DEFAULT = "\x00default"  # a class's parameter no config of the run set (no YAML value is this)
# (prefix of a class's parameters, the key naming the class) in the recorded settings.
PARAMETER_KEYS = (("explorer.model_params.", "explorer.model_class"), ("transfer.map_params.", "transfer.map_class"))


def _separate_configurations(frame: pd.DataFrame, notes: list) -> pd.DataFrame:
    """Runs of one (experiment, robot, label) whose recorded settings differ (a sweep over a key
    the label does not show, such as ``transfer.source_data`` or ``explorer.k``) get the keys
    that differ appended to their label, so no curve averages two configurations; runs of a
    paper preset's condition are compared with the preset's own settings instead (``variant``
    marks the renamed). Files without recorded settings (``results.json`` holds them since this
    was added) keep their label, and a group with one is compared only against a preset."""
    if "settings" not in frame.columns:
        return frame
    from kt.config import preset_settings  # composes the packaged presets: only when needed

    files = frame.drop_duplicates("source_file")
    renamed = {}
    for (experiment, robot, label), group in files.groupby(["experiment", "robot", "label"]):
        recorded = group["settings"].fillna("")
        preset = preset_settings(experiment).get(label) if PAPER_ROBOTS.get(experiment) == robot else None
        if preset is not None:
            preset = {**UNRECORDED_DEFAULTS, **preset}
        # Files that recorded no settings (older kt, hand-made): beside a preset each other file
        # is still compared with it; without one, the group cannot be told apart at all.
        known = recorded != ""
        if not known.any() or (preset is None and not known.all()):
            if known.any():  # a CSV copied without its results.json, or one of an older kt
                notes.append(f"{experiment} / {label}: {int((~known).sum())} of {len(known)} runs recorded no "
                             "settings (no results.json), so kt-plot cannot tell whether they share the "
                             "others' configuration; they are one curve with them")
            continue
        parsed = {source: json.loads(text) for source, text in zip(group["source_file"][known], recorded[known])}
        for key, default in UNRECORDED_DEFAULTS.items():
            if any(key in p for p in parsed.values()):
                for p in parsed.values():
                    p.setdefault(key, default)
        # A class's parameters are recorded one key each, and none for {}: a run of the class
        # without a parameter another run of it sets ran the class's default (shown "default"),
        # which is neither unknown nor a parameter set to null.
        for prefix, owner in PARAMETER_KEYS:
            names = {}  # per class: the parameters some run of it sets
            for p in parsed.values():
                names.setdefault(p.get(owner), set()).update(k for k in p if k.startswith(prefix))
            for p in parsed.values():
                if p.get(owner) is not None:
                    for name in names[p[owner]]:
                        p.setdefault(name, _CLASS_DEFAULT)
        # A key some files lack (an option that does nothing there, a field another kt version
        # did not have) is compared among the files that recorded it: box-goal runs record no
        # goal_cell, and workspace runs with two cells beside them are two configurations.
        # A run's length is none either where a shorter run is the longer one's first part (same
        # seed, same rows up to its end): without transfer, or with transfer.n_source set (by
        # default a transfer maps as many source samples as the run is long).
        keys = set.union(*(set(p) for p in parsed.values()))
        if all(p.get("transfer.method") == "none" or p.get("transfer.n_source") is not None
               for p in parsed.values()) and _lengths_line_up(frame, parsed):
            keys -= SAME_CURVE_KEYS
        keys = sorted(keys)
        # Keys that differ among the files that recorded them; beside a preset, also the keys
        # whose value differs from the preset's own (a key the preset has no value for, such as
        # explorer.model_batch or a workspace run's goal_cell, is compared among the files).
        differing = [key for key in keys if (preset is None or key not in preset)
                     and len({json.dumps(p[key], sort_keys=True) for p in parsed.values() if key in p}) > 1]
        if preset is not None:  # a paper preset's condition: what differs from the preset's own
            differing = sorted(set(differing) | {key for key in keys if key in preset
                                                 for p in parsed.values() if key in p and p[key] != preset[key]})
        if not differing:
            continue
        for source, settings in parsed.items():
            shown = [key for key in differing if key in settings
                     and (preset is None or key not in preset or settings[key] != preset[key])]
            renamed[source] = " ".join([label] + [f"{key}={_setting(settings[key])}" for key in shown])
        new = sorted(set(renamed[source] for source in parsed), key=_natural)
        if preset is not None:
            own = (f"the paper's figure and claims use the preset's own runs, labelled {label}"
                   if label in new else "none of them is the preset's own, so the claims have none")
            notes.append(f"{experiment} / {label} holds runs that differ from the preset's condition in "
                         f"{', '.join(differing)}: kept apart as {'; '.join(new)} ({own})")
        else:
            notes.append(f"{experiment} / {label} holds runs of {len(new)} configurations, which differ in "
                         f"{', '.join(differing)}: kept apart as {'; '.join(new)}")
    frame = frame.copy()
    # A run named by how it differs is no run of its (or its preset's) plain label: no claim uses
    # it. The flag stays through a second prepare, which no longer sees what it differed from.
    named = np.array([source in renamed and renamed[source] != label
                      for source, label in zip(frame["source_file"], frame["label"])], dtype=bool)
    before = frame["variant"].fillna(False).astype(bool).to_numpy() if "variant" in frame.columns else False
    frame["variant"] = named | before
    if renamed:
        frame["label"] = [renamed.get(source, label) for source, label in zip(frame["source_file"], frame["label"])]
    return frame


def _note_unnamed_differences(frame: pd.DataFrame, notes: list) -> None:
    """Note the labels of one (experiment, robot) whose runs differ in a key outside the transfer
    that no label names (scratch explored with explorer.noise=0.1, lpa@120 with 0.05): a figure
    and a table set them side by side as if the transfer were all that differed."""
    if "settings" not in frame.columns:
        return
    files = frame.drop_duplicates("source_file")
    for (experiment, robot), group in files.groupby(["experiment", "robot"]):
        seen = {}  # key -> {label: {value as JSON}}
        for label, text in zip(group["label"], group["settings"].fillna("")):
            if not text:
                continue
            for key, value in {**UNRECORDED_DEFAULTS, **json.loads(text)}.items():
                if not key.startswith(("transfer.", "schedule.transfer_at")) and key not in SAME_CURVE_KEYS \
                        and f"{key}=" not in label:  # a variant's label names its key
                    seen.setdefault(key, {}).setdefault(label, set()).add(json.dumps(value, sort_keys=True))
        for key, per_label in sorted(seen.items()):
            if len(per_label) > 1 and len(set.union(*per_label.values())) > 1:
                shown = "; ".join(f"{label}: {', '.join(_setting(json.loads(v)) for v in sorted(values))}"
                                  for label, values in sorted(per_label.items()))
                notes.append(f"{experiment} / {robot}: its labels differ in {key} ({shown}), which no "
                             "label names: its figure and table set them side by side as if only the "
                             "transfer differed")


def _lengths_line_up(frame, parsed: dict) -> bool:
    """Whether, among the runs that agree on every key but their length, each run's evaluation
    times are all evaluation times of the longest, so a shorter run's rows are the longer runs'
    up to its end. A 270 s run beside 600 s runs of its configuration, evaluated every 60 s, has
    a last row at 270 s that no longer run has: merged, that point would be its seed's alone, a
    kink in the mean curve. (Runs that differ in another key are kept apart by it anyway.)"""
    groups = {}
    for source, settings in parsed.items():
        rest = {k: v for k, v in settings.items() if k not in SAME_CURVE_KEYS}
        groups.setdefault(json.dumps(rest, sort_keys=True), []).append(source)
    rows = frame[frame["source_file"].isin(list(parsed))]
    times = {source: np.sort(group["time"].to_numpy(dtype=float)) for source, group in rows.groupby("source_file")}
    for sources in groups.values():
        found = [times[s] for s in sources if s in times and len(times[s])]
        longest = max(found, key=lambda t: t[-1], default=None)
        if longest is not None and not all(
                np.isclose(t[:, None], longest[None, :], rtol=0, atol=_TOL).any(axis=1).all() for t in found):
            return False
    return True


def _setting(value) -> str:
    """A value as a label shows it: short, but never two values alike (0.1234567 is not 0.123457)."""
    if value == _CLASS_DEFAULT:
        return "default"
    if isinstance(value, float):
        return f"{value:g}" if float(f"{value:g}") == value else repr(value)
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(",", ":"))


def _recorded_tolerance(frame) -> pd.Series:
    """Each row's ``evaluation.tolerance`` (m) as its results.json recorded it; NaN if it did not."""
    if "settings" not in frame.columns:
        return pd.Series(np.nan, index=frame.index)
    known = {}
    for text in frame["settings"].fillna("").unique():
        try:
            known[text] = float(json.loads(text)["evaluation.tolerance"])
        except (ValueError, KeyError, TypeError):
            known[text] = np.nan
    return frame["settings"].fillna("").map(known).astype(float)


SOURCE_DATA_TEXT = {
    "correspondence": "around the target's explored commands",
    "uniform": "uniform over the source's joint range",
    "babbling": "the source's own goal babbling",
}


def source_data_text(frame, experiment, robot=None) -> str | None:
    """``source data: uniform over the source's joint range``: what the transfer runs of these
    rows recorded as ``transfer.source_data`` (the same labels mean other runs under another);
    None without transfer runs or records."""
    rows = _select(frame, experiment, robot)
    if "settings" not in rows.columns:
        return None
    values = set()
    for text in rows.loc[rows["transfer"].fillna("none") != "none", "settings"].fillna("").unique():
        try:
            values.add(json.loads(text)["transfer.source_data"])
        except (ValueError, KeyError, TypeError):
            continue
    if not values:
        return None
    return "source data: " + " / ".join(f"{v} ({SOURCE_DATA_TEXT.get(v, v)})" for v in sorted(values))


def tolerance_text(frame, experiment=None, robot=None) -> str:
    """The reaching tolerance of these rows for a figure or a table: ``0.01 m``, or the values
    when they differ, or ``evaluation.tolerance`` when no file recorded it."""
    rows = frame if experiment is None else _select(frame, experiment, robot)
    values = sorted(rows["tolerance"].dropna().unique()) if "tolerance" in rows.columns else []
    if not values:
        return "evaluation.tolerance"
    return " / ".join(f"{v:g}" for v in values) + " m"


def claim_rows(frame) -> pd.DataFrame:
    """The rows the claims use: ``paper_rows`` evaluated at the paper's tolerance (or unrecorded),
    without the variants ``_separate_configurations`` named (``lpa@900 explorer.k=5``)."""
    frame = paper_rows(frame)
    if "variant" in frame.columns:
        frame = frame[~frame["variant"].fillna(False).astype(bool)]
    if "tolerance" not in frame.columns:
        return frame
    return frame[frame["tolerance"].isna() | (frame["tolerance"] == PAPER_TOLERANCE)]


def paper_rows(frame) -> pd.DataFrame:
    """The rows the paper's figures and claims may use: of a paper experiment only those of its
    robot pair (``PAPER_ROBOTS``), whose curves they describe; every other row as it is."""
    paper = frame["experiment"].map(PAPER_ROBOTS)
    return frame[paper.isna() | (paper == frame["robot"])]


_SELECTIONS: dict[int, tuple[weakref.ref, int, dict]] = {}  # id(frame) -> (frame, rows, positions)


def _select(frame, experiment, robot=None, label=None) -> pd.DataFrame:
    """``frame``'s rows of ``experiment`` (and ``robot``, ``label``). Which rows each selection
    holds is found once per frame: the report selects hundreds of times, and comparing the text
    of every row each time was most of its cost (20 s of a 3000-run sweep's). The rows come
    from the frame as it is at each call (a changed column shows); an in-place change of the
    experiment, robot or label column of a frame already selected from would not."""
    entry = _SELECTIONS.get(id(frame))
    if entry is None or entry[0]() is not frame or entry[1] != len(frame):  # new (ids are reused only after death)
        key = id(frame)
        positions = {(name, None, None): rows for name, rows in frame.groupby("experiment", sort=False).indices.items()}
        entry = _SELECTIONS[key] = (weakref.ref(frame, lambda _: _SELECTIONS.pop(key, None)), len(frame), positions)
    positions = entry[2]
    if (experiment, robot, label) not in positions:
        rows = positions.get((experiment, None, None), np.arange(0))
        for column, value in (("robot", robot), ("label", label)):
            if value is not None:
                rows = rows[frame[column].to_numpy()[rows] == value]
        positions[experiment, robot, label] = rows
    return frame.take(positions[experiment, robot, label])


def experiments(frame) -> list[tuple[str, str]]:
    """The ``(experiment, robot)`` pairs present: known presets first, then the rest sorted."""
    pairs = frame[["experiment", "robot"]].drop_duplicates().itertuples(index=False)
    order = list(EXPECTED_LABELS)
    return sorted(
        (tuple(p) for p in pairs),
        key=lambda p: (order.index(p[0]) if p[0] in order else len(order), p[0], p[1]),
    )


def _first(values: pd.Series):
    values = values.dropna()
    return values.iloc[0] if len(values) else np.nan


def conditions(frame, experiment, robot=None) -> pd.DataFrame:
    """One row per label of ``experiment``: transfer, transfer_at, threshold, seeds; ordered.

    Order: ``scratch`` first, then by transfer time, unfiltered before thresholded, by threshold,
    by label.
    """
    rows = _select(frame, experiment, robot)
    if rows.empty:
        return pd.DataFrame(columns=["transfer", "transfer_at", "threshold", "seeds"])
    table = rows.groupby("label").agg(
        transfer=("transfer", _first),
        transfer_at=("transfer_at", _first),
        threshold=("threshold", _first),
        seeds=("seed", "nunique"),
    )
    order = sorted(
        table.index,
        key=lambda label: (
            label != REFERENCE,
            _nan_last(table.at[label, "transfer_at"]),
            not math.isnan(table.at[label, "threshold"]),
            _nan_last(table.at[label, "threshold"]),
            _natural(label),
        ),
    )
    return table.loc[order]


def _natural(label: str) -> tuple:
    """A label's sort key with its numbers as numbers: ``k=3`` before ``k=10``. Text and numbers
    alternate (re.split keeps the numbers at odd places), so keys compare part by part."""
    parts = re.split(r"(\d+(?:\.\d+)?(?:e[-+]?\d+)?)", label)
    return tuple(float(p) if i % 2 else p for i, p in enumerate(parts))


def _nan_last(value) -> float:
    return math.inf if value is None or math.isnan(value) else float(value)


def seed_counts(frame) -> pd.DataFrame:
    """Seeds and last evaluation time per condition: experiment, robot, label, seeds, last_time."""
    table = frame.groupby(["experiment", "robot", "label"]).agg(
        seeds=("seed", "nunique"), last_time=("time", "max")
    )
    return table.reset_index()


def under_seeded(frame) -> list[tuple[str, str, int, int]]:
    """``(condition, label, seeds, most)`` for conditions with fewer seeds than the most-seeded
    condition of the same experiment and robot; ``condition`` is the experiment, with the robot
    in brackets when the experiment holds runs of several."""
    counts = seed_counts(frame)
    robots = counts.groupby("experiment")["robot"].nunique()
    found = []
    for (experiment, robot), group in counts.groupby(["experiment", "robot"], sort=True):
        most = int(group["seeds"].max())
        name = experiment if robots[experiment] == 1 else f"{experiment} ({robot})"
        for row in group.itertuples():
            if row.seeds < most:
                found.append((name, row.label, int(row.seeds), most))
    return found


def missing_labels(frame) -> list[tuple[str, str]]:
    """``(experiment, label)`` of a paper preset's conditions that no file holds."""
    found = []
    for experiment, labels in EXPECTED_LABELS.items():
        present = set(_select(frame, experiment)["label"])
        if present:
            found.extend((experiment, label) for label in labels if label not in present)
    return found


def time_at_or_before(times, t):
    """The latest of ``times`` at or before ``t`` seconds, or None."""
    times = np.asarray(times, dtype=float)
    eligible = times[times <= t + _TOL]
    return float(eligible.max()) if eligible.size else None


def time_at_or_after(times, t):
    """The earliest of ``times`` at or after ``t`` seconds, or None."""
    times = np.asarray(times, dtype=float)
    eligible = times[times >= t - _TOL]
    return float(eligible.min()) if eligible.size else None


def duration(frame, experiment, robot=None) -> float:
    """The last evaluation time of ``experiment`` (seconds)."""
    return float(_select(frame, experiment, robot)["time"].max())


def curve_stats(frame, experiment, robot=None, column="reaching_rate") -> pd.DataFrame:
    """Mean, s.d. (ddof=1) and seed count of ``column`` per label and time.

    Returns columns ``label, time, mean, std, n``; ``std`` is NaN for a single seed.
    """
    rows = _select(frame, experiment, robot)
    stats = rows.groupby(["label", "time"])[column].agg(mean="mean", std="std", n="count")
    return stats.reset_index()


def before_transfer_stats(frame, experiment, robot=None, column="reaching_rate") -> pd.DataFrame:
    """Mean, s.d. and seed count of ``column`` just before each label's transfer, per label and
    time: the ``*_before_transfer`` values of the rows at a transfer time. Same columns as
    ``curve_stats``; no row for a label without them (scratch, a transfer between two
    evaluations, or results of a kt older than these columns)."""
    rows, before = _select(frame, experiment, robot), f"{column}_before_transfer"
    if before not in rows.columns:  # a frame made by hand without it
        return pd.DataFrame(columns=["label", "time", "mean", "std", "n"])
    stats = rows.groupby(["label", "time"])[before].agg(
        mean="mean", std="std", n="count")
    return stats[stats["n"] > 0].reset_index()


def rate_at(frame, experiment, label, time, robot=None, column="reaching_rate"):
    """``(mean, sd, n, actual_time)`` of ``column`` at the latest evaluation at or before
    ``time``, or None when the label or the time is absent, or ``time`` is past the label's last
    evaluation (a shorter run has no value at the longer runs' end)."""
    rows = _select(frame, experiment, robot, label)
    actual = time_at_or_before(rows["time"].unique(), time) if len(rows) else None
    if actual is None or time > rows["time"].max() + _TOL:
        return None
    values = rows.loc[np.isclose(rows["time"], actual, rtol=0, atol=_TOL), column].dropna()
    if values.empty:
        return None
    return float(values.mean()), float(values.std(ddof=1)), int(values.size), actual


def paired_difference(
    frame, experiment, label, time, reference=REFERENCE, column="reaching_rate", robot=None
):
    """Paired-by-seed ``label - reference`` of ``column`` at the latest evaluation at or before
    ``time`` that both conditions hold; None when either is absent or ends before ``time``.

    Only seeds present in both conditions count (``n``); the standard error is
    ``s.d.(differences, ddof=1) / sqrt(n)``.
    """
    rows = _select(frame, experiment, robot)
    own, ref = rows[rows["label"] == label], rows[rows["label"] == reference]
    if own.empty or ref.empty:
        return None
    common = np.intersect1d(own["time"].unique(), ref["time"].unique())
    actual = time_at_or_before(common, time)
    if actual is None or time > common.max() + _TOL:  # past the end of either run
        return None

    def at(part):
        part = part[np.isclose(part["time"], actual, rtol=0, atol=_TOL)]
        return part.set_index(["robot", "seed"])[column]

    joined = pd.concat([at(own), at(ref)], axis=1, join="inner", keys=["own", "ref"]).dropna()
    if joined.empty:
        return None
    diff = joined["own"] - joined["ref"]
    n = int(diff.size)
    se = float(diff.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    return Paired(mean=float(diff.mean()), se=se, n=n, time=actual)


def paired_curve(frame, experiment, label, reference=REFERENCE, column="reaching_rate",
                 robot=None) -> pd.DataFrame:
    """Paired-by-seed ``label - reference`` at every evaluation time both hold.

    Columns ``time, mean, se, n`` (as :func:`paired_difference`, one row per time), by time.
    """
    rows = _select(frame, experiment, robot)
    key = ["robot", "seed", "time"]
    own = rows[rows["label"] == label].set_index(key)[column]
    ref = rows[rows["label"] == reference].set_index(key)[column]
    joined = pd.concat([own, ref], axis=1, join="inner", keys=["own", "ref"]).dropna()
    diff = (joined["own"] - joined["ref"]).groupby(level="time")
    curve = diff.agg(mean="mean", sd="std", n="count").reset_index()
    curve["se"] = curve["sd"] / np.sqrt(curve["n"])
    return curve[["time", "mean", "se", "n"]].sort_values("time").reset_index(drop=True)


def per_seed(frame, experiment, label, column, robot=None) -> pd.Series:
    """One value per seed: the mean of the non-empty ``column`` values of each run."""
    rows = _select(frame, experiment, robot, label)
    return rows.groupby("seed")[column].mean().dropna()


def transfer_labels(frame, experiment, transfer) -> dict[float, str]:
    """``{transfer time: label}`` of the unfiltered ``transfer`` conditions of ``experiment``.

    Several labels at one time: the canonical ``{transfer}@{T}`` wins, else the first in order.
    """
    table = conditions(frame, experiment)
    if table.empty:
        return {}
    chosen = table[(table["transfer"] == transfer) & table["threshold"].isna()]
    found: dict[float, str] = {}
    for label, row in chosen.iterrows():
        if math.isnan(row["transfer_at"]):
            continue
        at = float(row["transfer_at"])
        if at not in found or label == f"{transfer}@{at:g}":
            found[at] = label
    return dict(sorted(found.items()))


def threshold_labels(frame, experiment) -> dict[float, str]:
    """``{threshold (m): label}`` of the filtered conditions of ``experiment``.

    Several labels at one threshold (the preset's ``lpa@900 thr=0.005`` and a variant ``... w=0.5``):
    the preset's label wins, then the plain ``{transfer}@{T} thr={t}``, else the first in order.
    """
    table = conditions(frame, experiment)
    if table.empty:
        return {}
    chosen = table[table["threshold"].notna()]
    expected = EXPECTED_LABELS.get(experiment, [])
    found: dict[float, tuple[int, str]] = {}
    for label, row in chosen.iterrows():
        threshold = float(row["threshold"])
        plain = f"{row['transfer']}@{row['transfer_at']:g} thr={threshold:g}"
        rank = 0 if label in expected else 1 if label == plain else 2
        if threshold not in found or rank < found[threshold][0]:
            found[threshold] = (rank, label)
    return {threshold: label for threshold, (_, label) in found.items()}


def transfer_time(frame, experiment, label) -> float | None:
    """The transfer time (s) of ``label``: its ``transfer_at`` column, else ``@T`` in the label."""
    value = _first(_select(frame, experiment, label=label)["transfer_at"])
    if not (isinstance(value, float) and math.isnan(value)):
        return float(value)
    match = re.search(r"@(\d+(?:\.\d+)?)", label)
    return float(match.group(1)) if match else None


# --------------------------------------------------------------------------- formatting


def _fmt_stat(mean, sd, n=None, percent=False, digits=None) -> str:
    scale, default, unit = (100.0, 1, " %") if percent else (1.0, 3, "")
    digits = default if digits is None else digits
    text = f"{mean * scale:.{digits}f}"
    text += f" ± {sd * scale:.{digits}f}{unit}" if not math.isnan(sd) else f"{unit} (1 seed)"
    return text if n is None else f"{text} (n={n})"


def _fmt_paired(p: Paired) -> str:
    se = f"{p.se:.3f} s.e." if not math.isnan(p.se) else "no s.e. (1 seed)"
    return f"{p.mean:+.3f} ± {se} (n={p.n})"


def _fmt_series(values: pd.Series, percent=True, digits=None) -> str:
    return _fmt_stat(float(values.mean()), float(values.std(ddof=1)), int(values.size), percent,
                     digits)


def _md_table(header, rows) -> str:
    def cell(value):
        return str(value).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(map(cell, header)) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(map(cell, row)) + " |" for row in rows]
    return "\n".join(lines)


def _verdict(ok: bool) -> str:
    return REPRODUCED if ok else NOT_REPRODUCED


# --------------------------------------------------------------------------- claim helpers


def _need(frame, experiment):
    if not (frame["experiment"] == experiment).any():
        raise _Missing(f"no {experiment} results")


def _need_transfers(frame, experiment, transfer) -> dict[float, str]:
    _need(frame, experiment)
    found = transfer_labels(frame, experiment, transfer)
    if not found:
        raise _Missing(f"{experiment} has no {transfer}@T condition")
    return found


def _need_label(labels: dict, key, experiment):
    if key not in labels:
        raise _Missing(f"{experiment} has no condition for {key:g}")
    return labels[key]


def _paired(frame, experiment, label, time, reference=REFERENCE) -> Paired:
    found = paired_difference(frame, experiment, label, time, reference)
    if found is None:
        raise _Missing(f"{experiment}: no paired {label} / {reference} rows at {time:g} s")
    return found


def _first_after_transfer(frame, experiment, label, at=None) -> float:
    """The first evaluation of ``label`` at or after its transfer (or ``at``), in seconds."""
    at = transfer_time(frame, experiment, label) if at is None else at
    if at is None:
        raise _Missing(f"{experiment}: {label} has no transfer time")
    when = time_at_or_after(_select(frame, experiment, label=label)["time"].unique(), at)
    if when is None:
        raise _Missing(f"{experiment}: {label} has no evaluation after its transfer at {at:g} s")
    return when


def _lift(frame, experiment, label, at=None) -> Paired:
    """Paired ``label - scratch`` at the first evaluation at or after the transfer."""
    return _paired(frame, experiment, label, _first_after_transfer(frame, experiment, label, at))


def _final(frame, experiment, label, reference=REFERENCE) -> Paired:
    return _paired(frame, experiment, label, duration(frame, experiment), reference)


def _each(found: dict, text, prefix="T=", unit="s") -> str:
    """``"T=60 s: ...; T=120 s: ..."`` for a dict keyed by seconds (or another ``unit``)."""
    return "; ".join(f"{prefix}{key:g} {unit}: {text(value)}" for key, value in found.items())


def _accuracy(frame, experiment, label) -> pd.Series:
    values = per_seed(frame, experiment, label, "transfer_accuracy")
    if values.empty:
        raise _Missing(f"{experiment}: {label} has no transfer_accuracy")
    return values


def fraction_times(frame, experiment) -> list[tuple[float, float]]:
    """``(fraction, evaluation time)`` for Fig. 5b: the latest evaluation at or before each
    fraction of the duration."""
    times = _select(frame, experiment)["time"].unique()
    total = duration(frame, experiment)
    pairs = [(f, time_at_or_before(times, f * total)) for f in FRACTIONS]
    return [(f, t) for f, t in pairs if t is not None]


def _best_threshold(frame, experiment, time) -> tuple[float, str, float]:
    """``(threshold, label, mean rate)`` of the best thresholded condition at ``time``."""
    best = None
    for threshold, label in threshold_labels(frame, experiment).items():
        found = rate_at(frame, experiment, label, time)
        if found is not None and (best is None or found[0] > best[2]):
            best = (threshold, label, found[0])
    if best is None:
        raise _Missing(f"{experiment} has no thresholded condition at {time:g} s")
    return best


# --------------------------------------------------------------------------- claims: two-link


def _claim_lpa_boost(frame):
    labels = _need_transfers(frame, "fig3b", "lpa")
    lifts = {t: _lift(frame, "fig3b", lab) for t, lab in labels.items()}
    return _each(lifts, _fmt_paired), all(p.mean > 0 for p in lifts.values())


def _claim_lift_target(frame):
    label = _need_label(_need_transfers(frame, "fig3b", "lpa"), 180.0, "fig3b")
    lift = _lift(frame, "fig3b", label)
    return f"{label} at {lift.time:g} s: {_fmt_paired(lift)}", lift.mean >= LIFT_TARGET


def _claim_late_final(frame):
    late = {t: lab for t, lab in _need_transfers(frame, "fig3b", "lpa").items() if t >= 180}
    if not late:
        raise _Missing("fig3b has no lpa@T with T >= 180 s")
    finals = {t: _final(frame, "fig3b", lab) for t, lab in late.items()}
    return _each(finals, _fmt_paired), all(p.mean >= -p.se_or_zero for p in finals.values())


def _claim_early_final(frame):
    early = {t: lab for t, lab in _need_transfers(frame, "fig3b", "lpa").items() if t in (60, 120)}
    if not early:
        raise _Missing("fig3b has neither lpa@60 nor lpa@120")
    finals = {t: _final(frame, "fig3b", lab) for t, lab in early.items()}
    return _each(finals, _fmt_paired), all(p.mean <= p.se_or_zero for p in finals.values())


def _pa_and_lpa_lifts(frame) -> dict:
    """``{T: (PA's lift, LPA's lift)}`` at the transfer times fig3a and fig3b share."""
    pa = _need_transfers(frame, "fig3a", "pa")
    lpa = _need_transfers(frame, "fig3b", "lpa")
    common = sorted(set(pa) & set(lpa))
    if not common:
        raise _Missing("fig3a and fig3b share no transfer time")
    return {t: (_lift(frame, "fig3a", pa[t]), _lift(frame, "fig3b", lpa[t])) for t in common}


def _claim_pa_smaller_lift(frame):
    pairs = _pa_and_lpa_lifts(frame)
    text = _each(pairs, lambda p: f"PA {p[0].mean:+.3f} vs LPA {p[1].mean:+.3f}")
    return text, all(p.mean < q.mean for p, q in pairs.values())


def _claim_pa_slight_lift(frame):
    ratios = {t: p.mean / q.mean for t, (p, q) in _pa_and_lpa_lifts(frame).items()}
    return _each(ratios, lambda r: f"PA's lift {r:.0%} of LPA's"), all(r <= SLIGHT for r in ratios.values())


def _claim_pa_degrades(frame):
    labels = _need_transfers(frame, "fig3a", "pa")
    finals = {t: _final(frame, "fig3a", lab) for t, lab in labels.items()}
    return _each(finals, _fmt_paired), all(p.mean < 0 for p in finals.values())


def _claim_two_link_accuracy(frame):
    label = _need_label(_need_transfers(frame, "fig3b", "lpa"), 180.0, "fig3b")
    values = _accuracy(frame, "fig3b", label)
    return f"{label}: {_fmt_series(values)}", values.mean() >= ACCURACY_AIM


# --------------------------------------------------------------------------- claims: three-link


def _fig4_label(frame, experiment="fig4") -> str:
    found = _need_transfers(frame, experiment, "lpa")
    return found.get(900.0, next(iter(found.values())))


def _claim_fig4_boost(frame, experiment="fig4"):
    label = _fig4_label(frame, experiment)
    lift = _lift(frame, experiment, label)
    return f"{label} at {lift.time:g} s: {_fmt_paired(lift)}", lift.mean > 0


def _claim_fig4_degrades(frame, experiment="fig4"):
    label = _fig4_label(frame, experiment)
    at = transfer_time(frame, experiment, label)
    curve = paired_curve(frame, experiment, label)
    after = curve[curve["time"] >= at - _TOL]
    below = after[after["mean"] < 0]
    crossing = float(below["time"].iloc[0]) if len(below) else None
    # The mean's first dip can be noise (-0.0003 at 1980 s): say when it is beyond 2 paired s.e.
    clear = after[after["mean"] + TIE_SE * after["se"] < 0]  # none without an s.e. (one seed)
    final = _final(frame, experiment, label)
    when = "never" if crossing is None else f"{crossing:g} s"
    if crossing is not None and after["se"].notna().any():
        when += f" (by more than {TIE_SE:g} s.e. from {float(clear['time'].iloc[0]):g} s)" if len(clear) else \
            f" (never by more than {TIE_SE:g} s.e.)"
    text = f"{label} first below scratch: {when}; final ({final.time:g} s): {_fmt_paired(final)}"
    return text, final.mean < 0 and crossing is not None and crossing > at + _TOL


def _claim_fig4_accuracy(frame, experiment="fig4"):
    label = _fig4_label(frame, experiment)
    values = _accuracy(frame, experiment, label)
    close = abs(values.mean() - PAPER_ACCURACY_THREE_LINK) <= ACCURACY_TOLERANCE
    return f"{label}: {_fmt_series(values)}", close


def _claim_fig4_accuracy_aim(frame, experiment="fig4"):
    label = _fig4_label(frame, experiment)
    values = _accuracy(frame, experiment, label)
    return f"{label}: {_fmt_series(values)}", values.mean() >= ACCURACY_AIM


def _claim_reuse(frame):
    _need(frame, "fig5")
    rows = reuse_rows(frame)
    measured = [r for r in rows if r[3] is not None]
    if not measured:
        raise _Missing("fig5 has no reuse_fraction for the paper's thresholds")
    text = "; ".join(f"{r[0]:g} m: {r[2]}" for r in measured)
    return text, all(r[3] for r in measured) and len(measured) == len(PAPER_REUSE)


def reuse_rows(frame) -> list[tuple]:
    """Fig. 5 reuse fractions: ``(threshold, paper text, kt text, within tolerance or None)``."""
    labels = threshold_labels(frame, "fig5")
    rows = []
    for threshold, paper in PAPER_REUSE.items():
        label = next((lab for t, lab in labels.items() if np.isclose(t, threshold)), None)
        values = pd.Series(dtype=float)
        if label is not None:
            values = per_seed(frame, "fig5", label, "reuse_fraction")
        if values.empty:
            rows.append((threshold, f"{paper * 100:.2f} %", "missing", None))
        else:
            ok = abs(values.mean() - paper) <= REUSE_TOLERANCE
            kt = _fmt_series(values, digits=2)
            rows.append((threshold, f"{paper * 100:.2f} %", kt, bool(ok)))
    return rows


def _tied(p: Paired) -> bool:
    """A paired difference not resolved from zero: within ``TIE_SE`` standard errors."""
    return abs(p.mean) <= TIE_SE * p.se_or_zero


def _claim_best_threshold(frame):
    _need(frame, "fig5")
    labels = threshold_labels(frame, "fig5")
    paper = labels.get(0.005)
    checked = []  # (time, best, thresholds tied with it, the paper's 0.005 m against it)
    for _, t in fraction_times(frame, "fig5"):
        best = _best_threshold(frame, "fig5", t)
        against = {thr: _paired(frame, "fig5", lab, t, best[1]) for thr, lab in labels.items()
                   if not np.isclose(thr, best[0]) and rate_at(frame, "fig5", lab, t) is not None}
        tied = [thr for thr, p in against.items() if _tied(p)]
        checked.append((t, best, tied, None if paper is None else against.get(0.005)))

    def said(t, b, tied, p):  # the paper's 0.005 m, paired by seed against the best
        text = f"{b[0]:g} m ({b[2]:.3f}" + "".join(f"; tied with {thr:g} m" for thr in tied)
        return text + (")" if p is None else f"; 0.005 m {_fmt_paired(p)})")

    text = "; ".join(f"at {c[0]:g} s: {said(*c)}" for c in checked)
    return text, all(np.isclose(b[0], 0.005) or any(np.isclose(thr, 0.005) for thr in tied)
                     for _, b, tied, _ in checked)


def _claim_early_benefit(frame):
    _need(frame, "fig5")
    times = dict(fraction_times(frame, "fig5"))
    if 0.2 not in times or 1.0 not in times:
        raise _Missing("fig5 lacks evaluations at 20 % or 100 % of the duration")
    lifts = {}
    for fraction in (0.2, 1.0):
        threshold, label, _ = _best_threshold(frame, "fig5", times[fraction])
        lifts[fraction] = (threshold, _paired(frame, "fig5", label, times[fraction]))
    text = "; ".join(
        f"{f:.0%} ({p.time:g} s, best {thr:g} m): {_fmt_paired(p)}" for f, (thr, p) in lifts.items()
    )
    return text, lifts[0.2][1].mean > lifts[1.0][1].mean


def _small_and_large(frame) -> tuple[dict, dict]:
    """Fig. 5a's two groups: ``{threshold: label}`` for 0.005 and 0.01 m, and for 0.02 and 0.05 m."""
    _need(frame, "fig5")
    labels = threshold_labels(frame, "fig5")
    small = {t: labels[t] for t in (0.005, 0.01) if t in labels}
    large = {t: labels[t] for t in (0.02, 0.05) if t in labels}
    if not small or not large:
        raise _Missing("fig5 lacks thr=0.005 and 0.01, or thr=0.02 and 0.05")
    return small, large


def _group_differences(frame, when) -> dict:
    """``{(large, small): paired large - small}`` at ``when(label)``, every pair of the groups."""
    small, large = _small_and_large(frame)
    return {(a, b): _paired(frame, "fig5", large[a], when(large[a]), small[b])
            for a in large for b in small}


def _fmt_groups(found: dict) -> str:
    return "; ".join(f"{a:g} − {b:g} m: {_fmt_paired(p)}" for (a, b), p in found.items())


def _claim_large_lift_less(frame):
    found = _group_differences(frame, lambda label: _first_after_transfer(frame, "fig5", label))
    return "lift, " + _fmt_groups(found), all(p.mean < 0 for p in found.values())


def _claim_large_thresholds(frame):
    total = duration(frame, "fig5")
    found = _group_differences(frame, lambda label: total)
    return "final, " + _fmt_groups(found), all(p.mean < 0 for p in found.values())


def _claim_tiny_threshold(frame):
    _need(frame, "fig5")
    labels = threshold_labels(frame, "fig5")
    tiny = _need_label(labels, 0.001, "fig5")
    others = {t: lab for t, lab in labels.items() if t > 0.001}
    if not others:
        raise _Missing("fig5 has no threshold above 0.001 m")
    lift = _lift(frame, "fig5", tiny)
    against = {t: _paired(frame, "fig5", tiny, lift.time, lab) for t, lab in others.items()}
    # "Small" read as claim e' reads "slight": at most SLIGHT of each larger threshold's lift
    # (a larger threshold that does not lift leaves no ratio, and no "small" either).
    ratios = {}
    for t, lab in others.items():
        other = _try(lambda lab=lab: _lift(frame, "fig5", lab).mean)
        ratios[t] = lift.mean / other if isinstance(other, float) and other > 0 else math.nan

    def share(t):
        return f"{ratios[t]:.0%} of its lift" if math.isfinite(ratios[t]) else "its lift is not positive"

    text = f"lift {_fmt_paired(lift)}; " + "; ".join(
        f"vs {t:g} m: {_fmt_paired(p)} ({share(t)})" for t, p in against.items())
    return text, (lift.mean > 0 and all(p.mean < 0 for p in against.values())
                  and all(0 < r <= SLIGHT for r in ratios.values()))


# (key, claim, what the paper says, function(frame) -> (measured text, ok))
TWO_LINK_CLAIMS = (
    ("a", "LPA boosts at once: lpa@T − scratch at T > 0 for every T",
     "\"the learning progress is boosted instantly\" (Fig. 3b)", _claim_lpa_boost),
    ("b", f"LPA transfer at 180 s lifts the rate at 180 s by ≥ {LIFT_TARGET}",
     "not quantified (issue target)", _claim_lift_target),
    ("c", "LPA at T ≥ 180 s: final rate no worse than scratch (mean ≥ −1 s.e.)",
     "beneficial for final performance at 180 s and beyond", _claim_late_final),
    ("d", "LPA at 60 and 120 s: final rate not better than scratch (mean ≤ +1 s.e.)",
     "final benefit only from 180 s", _claim_early_final),
    ("e", "PA's lift at T smaller than LPA's at each T",
     "PA's boost smaller than LPA's (Fig. 3a vs 3b)", _claim_pa_smaller_lift),
    ("e'", f"PA's lift at T at most {SLIGHT:.0%} of LPA's at each T",
     "PA gives \"only a slight boost\" (Fig. 3a)", _claim_pa_slight_lift),
    ("f", "PA final rate below scratch for every T",
     "PA barely helps and then degrades the model", _claim_pa_degrades),
    ("g", f"LPA transfer accuracy at 0.01 m, transfer at 180 s, ≥ {ACCURACY_AIM:.0%}",
     "not reported for two-link (project aim)", _claim_two_link_accuracy),
)

THREE_LINK_CLAIMS = (
    ("h", "instant boost at the transfer at 900 s", "\"an instant performance boost\" (Fig. 4b)",
     _claim_fig4_boost),
    ("i", "degradation: lpa@900 falls below scratch after the transfer and ends below it",
     "degrades after about 1800 s (negative transfer)", _claim_fig4_degrades),
    ("j", f"LPA transfer accuracy at 0.01 m about 92.75 % (± {ACCURACY_TOLERANCE * 100:g} points)",
     "about 92.75 %", _claim_fig4_accuracy),
    ("j'", f"LPA transfer accuracy at 0.01 m ≥ {ACCURACY_AIM:.0%}", "project aim",
     _claim_fig4_accuracy_aim),
)

FIG5_CLAIMS = (
    ("k", f"reuse fraction per threshold matches the paper (± {REUSE_TOLERANCE * 100:g} points)",
     "32.1 / 82.6 / 92.75 / 98.25 / 99.79 %", _claim_reuse),
    ("l", "0.005 m is the best threshold, or tied with the best (within 2 paired s.e.), at every fraction of time",
     "best at the threshold of 0.005 in all evaluations (Fig. 5b)", _claim_best_threshold),
    ("m", "benefit largest early: lift (best threshold − scratch) at 20 % > at 100 %",
     "benefit maximum in the early stages", _claim_early_benefit),
    ("n", "0.02 and 0.05 m end below 0.005 and 0.01 m (paired final difference < 0, each pair)",
     "asymptotic performance suffers from negative transfer", _claim_large_thresholds),
    ("n'", "0.02 and 0.05 m lift less than 0.005 and 0.01 m at the transfer (paired, each pair)",
     "\"a slightly worse performance boost than 0.005 and 0.01\" (Fig. 5a)", _claim_large_lift_less),
    ("o", f"0.001 m lifts (> 0), less than every larger threshold (paired), at most {SLIGHT:.0%} of each one's lift",
     "\"only a small improvement\" at 0.001 (Fig. 5a)", _claim_tiny_threshold),
)

# The same Fig. 4 claims on the fig4_uniform preset: source experience uniform over the source's
# joint limits instead of around the correspondences.
UNIFORM_CLAIMS = (
    ("h_u", "instant boost at the transfer at 900 s (uniform source data)",
     "\"an instant performance boost\" (Fig. 4b)",
     functools.partial(_claim_fig4_boost, experiment="fig4_uniform")),
    ("i_u", "degradation: lpa@900 falls below scratch after the transfer and ends below it "
     "(uniform source data)", "degrades after about 1800 s (negative transfer)",
     functools.partial(_claim_fig4_degrades, experiment="fig4_uniform")),
    ("j_u", f"LPA transfer accuracy at 0.01 m about 92.75 % (± {ACCURACY_TOLERANCE * 100:g} points)"
     " (uniform source data)", "about 92.75 %",
     functools.partial(_claim_fig4_accuracy, experiment="fig4_uniform")),
)

# (title, the experiments its claims read, the claims)
CLAIM_SECTIONS = (
    ("Two-link (Fig. 3)", ("fig3a", "fig3b"), TWO_LINK_CLAIMS),
    ("Three-link (Fig. 4)", ("fig4",), THREE_LINK_CLAIMS),
    ("Thresholds (Fig. 5)", ("fig5",), FIG5_CLAIMS),
    ("Three-link with uniform source data (fig4_uniform)", ("fig4_uniform",), UNIFORM_CLAIMS),
)
PAPER_SEEDS = 10  # the paper averages 10 runs per curve


def few_seeds(frame, experiments) -> str | None:
    """A sentence when the verdicts on ``experiments`` rest on fewer seeds than the paper's."""
    counts = {experiment: _claim_seeds(frame, experiment) for experiment in experiments}
    counts = {experiment: seeds for experiment, seeds in counts.items() if len(seeds)}
    if not counts or min(seeds.min() for seeds in counts.values()) >= PAPER_SEEDS:
        return None
    said = [f"{experiment} {seeds.min()}" + ("" if seeds.min() == seeds.max() else f"-{seeds.max()}")
            for experiment, seeds in counts.items()]
    return (f"Seeds per condition behind these verdicts: {', '.join(said)}, where the paper averages "
            f"{PAPER_SEEDS}; read verdicts from so few runs as indicative.")


def _claim_seeds(frame, experiment) -> pd.Series:
    """Per label the claims read (the preset's, where present), its seeds paired with scratch's:
    the n behind a paired difference (a label's own seeds for scratch itself)."""
    rows = _select(frame, experiment)
    seeds = {label: set(group["seed"]) for label, group in rows.groupby("label")}
    labels = [label for label in EXPECTED_LABELS.get(experiment, []) if label in seeds] or list(seeds)
    reference = seeds.get(REFERENCE)
    return pd.Series({label: len(seeds[label] & reference if reference and label != REFERENCE else seeds[label])
                      for label in labels}, dtype=int)


def check_claims(frame, claims) -> list[Claim]:
    """Evaluate a claims table; absent data gives a ``not measured`` row, never an exception."""
    checked = []
    for key, claim, paper, function in claims:
        try:
            measured, ok = function(frame)
            verdict = _verdict(bool(ok))
        except _Missing as missing:
            measured, verdict = f"missing: {missing}", MISSING
        checked.append(Claim(key, claim, paper, measured, verdict))
    return checked


def all_claims(frame) -> list[Claim]:
    """Every claim of every section, checked against prepared rows."""
    frame = claim_rows(prepare(frame)[0])
    return [c for _, _, claims in CLAIM_SECTIONS for c in check_claims(frame, claims)]


# --------------------------------------------------------------------------- negative transfer


def negative_transfer_rows(frame, experiment="negative_transfer") -> list[list[str]]:
    """One row per label: lift at the transfer, rates at 1800/3000/5000 s, reuse, criteria."""
    table = conditions(frame, experiment)
    oracle_lift = _try(lambda: _lift(frame, experiment, ORACLE))
    rows = []
    for label in table.index:
        lift = None if label == REFERENCE else _try(lambda: _lift(frame, experiment, label))
        rates = []
        for t in NEGATIVE_TRANSFER_TIMES:
            found = rate_at(frame, experiment, label, t)
            rates.append("—" if found is None else _fmt_stat(*found[:2]))
        reuse = per_seed(frame, experiment, label, "reuse_fraction")
        row = [label, int(table.at[label, "seeds"]),
               "—" if lift is None else f"{_fmt_paired(lift)} at {lift.time:g} s",
               *rates, "—" if reuse.empty else _fmt_series(reuse)]
        is_variant = label not in (REFERENCE, "lpa@900") and "thr=" not in label
        row += _criteria(frame, experiment, label, lift, oracle_lift) if is_variant else ["—"] * 4
        rows.append(row)
    return rows


def _try(function):
    try:
        return function()
    except _Missing:
        return None


def _criteria(frame, experiment, label, lift, oracle_lift) -> list[str]:
    """The three negative-transfer criteria, each ``pass``/``fail``/``n/a``, then all three."""
    if lift is None or oracle_lift is None:
        keeps = "n/a (no oracle)" if oracle_lift is None else "n/a"
    else:
        share = lift.mean / oracle_lift.mean if oracle_lift.mean > 0 else math.nan
        keeps = f"{'pass' if lift.mean >= KEEP_ORACLE_LIFT * oracle_lift.mean else 'fail'}"
        keeps += f" ({share:.0%})" if not math.isnan(share) else " (oracle lift ≤ 0)"
    dips = []
    if lift is not None:
        curve = paired_curve(frame, experiment, label)
        dips = list(curve.loc[curve["time"] >= lift.time - _TOL, "mean"])
    never = "n/a"
    if dips:
        never = f"{'pass' if min(dips) >= -MAX_DIP else 'fail'} (worst {min(dips):+.3f})"
    final = _try(lambda: _final(frame, experiment, label))
    ends = "n/a"
    if final is not None:
        ends = f"{'pass' if final.mean >= -final.se_or_zero else 'fail'} ({final.mean:+.3f})"
    verdicts = [keeps, never, ends]
    overall = "pass" if all(v.startswith("pass") for v in verdicts) else (
        "n/a" if any(v.startswith("n/a") for v in verdicts) else "fail")
    return verdicts + [overall]


# --------------------------------------------------------------------------- report sections


def _table_times(frame, experiment, robot) -> list[float]:
    """Evaluation times for the report's per-experiment table, final time excluded."""
    times = _select(frame, experiment, robot)["time"].unique()
    total = float(times.max())
    # At most 10 columns: the paper's 1000 s (two-link) every 120 s and 5000 s every 600 s, a 300 s
    # run every 60 s (a fixed 120 s per robot left a transfer at 180 s without its column).
    step = next((s for s in (60, 120, 300, 600, 1200, 3000, 6000) if total / s <= 10), total)
    chosen = []
    for target in np.arange(step, total, step):
        t = time_at_or_before(times, target)
        if t is not None and t not in chosen and not np.isclose(t, total):
            chosen.append(t)
    return chosen


def experiment_table(frame, experiment, robot) -> str:
    """Markdown table: per label, reaching rate (mean ± s.d.) over time, final, accuracy, reuse."""
    frame = _select(frame, experiment, robot)  # filter once; the loops below stay cheap
    table = conditions(frame, experiment, robot)
    times = _table_times(frame, experiment, robot)
    total = duration(frame, experiment, robot)
    extra = [c for c in ("transfer_accuracy", "reuse_fraction") if frame[c].notna().any()]
    # The step at the transfer within each run: the evaluation after it less the one just before.
    step = (frame["reaching_rate"] - frame["reaching_rate_before_transfer"]
            if "reaching_rate_before_transfer" in frame.columns else pd.Series(np.nan, index=frame.index))
    stepped = bool(step.notna().any())
    header = ["label", "seeds"] + [f"{t:g} s" for t in times] + [f"final ({total:g} s)"]
    if stepped:
        header.append("step at the transfer")
    # Transfer accuracy counts mapped points within the reaching tolerance (evaluation.tolerance).
    header += [c.replace("_", " ") + (f" (≤ {tolerance_text(frame, experiment, robot)})"
                                      if c == "transfer_accuracy" else "") for c in extra]
    def cell(found, seeds):  # a cell over fewer seeds than the label's (runs of other lengths) says so
        text = _fmt_stat(*found[:2])
        return text if found[2] >= seeds else f"{text} ({found[2]} of {seeds} seeds)"

    rows = []
    for label in table.index:
        seeds = int(table.at[label, "seeds"])
        row = [label, seeds]
        for t in times + [total]:
            found = rate_at(frame, experiment, label, t, robot)
            row.append("—" if found is None else cell(found, seeds))
        if row[-1] == "—":  # a shorter run: its own final, with its time
            end = float(_select(frame, experiment, robot, label)["time"].max())
            found = rate_at(frame, experiment, label, end, robot)
            if found is not None:
                row[-1] = f"{cell(found, seeds)}, at {end:g} s"
        if stepped:
            mine = step[(frame["label"] == label) & step.notna()]
            row.append("—" if mine.empty else
                       ("+" if mine.mean() >= 0 else "") + _fmt_stat(float(mine.mean()), float(mine.std(ddof=1))))
        for column in extra:
            values = per_seed(frame, experiment, label, column, robot)
            row.append("—" if values.empty else _fmt_series(values).rsplit(" (n=", 1)[0])
        rows.append(row)
    return _md_table(header, rows)


def _header(frame, files, skipped, notes) -> list[str]:
    lines = ["# kt results report", "",
             "Makondo & Rosman 2019, *Towards improving incremental learning of manipulator "
             "kinematics with inter-robot knowledge transfer*: reproduction by `kt`.", "",
             f"Read {files} results file(s) with {len(frame)} evaluation rows"
             + (f"; skipped {len(skipped)} unusable file(s):" if skipped else "."), ""]
    lines += [f"- {message}" for message in skipped]
    if skipped:
        lines.append("")
    lines += ["## Seeds per condition", ""]
    counts = seed_counts(frame).set_index(["experiment", "robot", "label"])
    rows = []
    for experiment, robot in experiments(frame):
        for label in conditions(frame, experiment, robot).index:
            found = counts.loc[(experiment, robot, label)]
            rows.append([experiment, robot, label, int(found["seeds"]), f"{found['last_time']:g}"])
    lines += [_md_table(["experiment", "robot", "label", "seeds", "last evaluation (s)"], rows), ""]
    bullets = [f"- partial sweep: {experiment} / {label} has {n} seed(s), fewer than the {most} "
               "of the most-seeded condition" for experiment, label, n, most in under_seeded(frame)]
    bullets += [f"- missing: {experiment} / {label} (a condition of the paper preset)"
                for experiment, label in missing_labels(frame)]
    bullets += [f"- note: {note}" for note in notes]
    lines += bullets + ([""] if bullets else [])
    lines += ["Conventions: curves and table entries are mean ± s.d. (ddof=1) over seeds; "
              "differences to scratch are paired by seed, mean ± standard error; \"at t\" is the "
              "latest evaluation at or before t; a transfer's lift is measured at the first "
              "evaluation at or after the transfer (which sees the model after it); a table's "
              "\"step at the transfer\" is that evaluation less the one of the same run just "
              "before the transfer, mean ± s.d. over seeds.", ""]
    return lines


def build_report(frame: pd.DataFrame, skipped=(), figures=(), prepared=None) -> str:
    """The whole markdown report for the rows of every results file read.

    ``skipped``: messages naming unusable files; ``figures``: figure file names to list. The
    rows are taken as read (``prepare`` runs here): files repeating rows count as read, and the
    report's notes name the repeats. ``prepared``: what ``prepare(frame)`` returned, if the
    caller has it (kt-plot does: preparing a 3000-run sweep takes seconds).
    """
    files = frame["source_file"].nunique() if "source_file" in frame.columns else 1
    frame, notes = prepare(frame) if prepared is None else prepared
    lines = _header(frame, files, list(skipped), notes)
    lines += ["## Results per experiment", ""]
    for experiment, robot in experiments(frame):
        source = source_data_text(frame, experiment, robot)
        lines += [f"### {experiment} ({robot})", "",
                  f"Reaching rate within {tolerance_text(frame, experiment, robot)}, mean ± s.d. "
                  "over seeds; transfer accuracy and reuse fraction per run."
                  + (f" The transfer runs' {source}." if source else ""), "",
                  experiment_table(frame, experiment, robot), ""]
    lines += ["## Claims check", ""]
    every_run, frame = frame, claim_rows(frame)
    for title, experiments_read, claims in CLAIM_SECTIONS:
        lines += [f"### {title}", ""]
        # No run of these presets at all: one line, not a table of gaps. Runs the claims leave
        # out (another robot, tolerance, a variant) keep the table, which says what is missing.
        if not every_run["experiment"].isin(experiments_read).any():
            run = " and ".join(f"`kt-run -m experiment={e} 'seed=range(10)'`" for e in experiments_read)
            lines += [f"{MISSING}: no {' or '.join(experiments_read)} results ({run}, or "
                      "`make reproduce`).", ""]
            continue
        checked = check_claims(frame, claims)
        lines += [_md_table(["", "claim", "paper says", "kt measured", "verdict"],
                            [[c.key, c.claim, c.paper, c.measured, f"**{c.verdict}**"]
                             for c in checked]), ""]
        if caution := few_seeds(frame, experiments_read):
            lines += [caution, ""]
        if title.startswith("Thresholds"):
            lines += ["Reuse fraction (share of source data kept) per threshold:", "",
                      _reuse_table(frame), ""]
    lines += _negative_transfer_section(frame)
    if figures:
        # One entry per figure, its PNG shown (docs/figures holds the PNGs of docs/report.md).
        stems = dict.fromkeys(name.rsplit(".", 1)[0] for name in figures)
        lines += ["## Figures", ""]
        for stem in stems:
            kinds = [name.rsplit(".", 1)[1] for name in figures if name.rsplit(".", 1)[0] == stem]
            shown = f"![{stem}](figures/{stem}.png)" if "png" in kinds else f"`figures/{stem}`"
            lines += [f"{shown} `figures/{stem}` ({', '.join(kinds)})", ""]
    return "\n".join(lines)


def _reuse_table(frame) -> str:
    within = f"within {REUSE_TOLERANCE * 100:g} points"
    header = ["threshold (m)", "paper", "kt (mean ± s.d.)", within]
    rows = [[f"{threshold:g}", paper, kt, "—" if ok is None else ("yes" if ok else "no")]
            for threshold, paper, kt, ok in reuse_rows(frame)]
    return _md_table(header, rows)


def _negative_transfer_section(frame) -> list[str]:
    lines = ["### Negative transfer: remedies against the ground-truth oracle", ""]
    if not (frame["experiment"] == "negative_transfer").any():
        return lines + [f"{MISSING}: no negative_transfer results.", ""]
    header = ["label", "seeds", "lift at transfer (paired)"]
    header += [f"rate at {t:g} s" for t in NEGATIVE_TRANSFER_TIMES]
    header += ["reuse fraction", f"keeps ≥ {KEEP_ORACLE_LIFT:.0%} of oracle lift",
               f"never > {MAX_DIP} below scratch", "ends ≥ scratch (−1 s.e.)", "all three"]
    source = source_data_text(frame, "negative_transfer")
    return lines + [
        f"Oracle: `{ORACLE}` (the paper's ground-truth filter). Criteria apply to every label "
        "that is not `scratch`, `lpa@900` or a `thr=` oracle."
        + (f" The transfer runs' {source}: compare them with fig4_uniform, not with fig4 and fig5, "
           "whose labels are the same." if source and "uniform" in source else ""), "",
        _md_table(header, negative_transfer_rows(frame)), ""]
