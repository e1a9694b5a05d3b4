"""kt-plot and the report on synthetic results with planted numbers (no experiment is run)."""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import shutil
import stat
import warnings

import numpy as np
import pandas as pd
import pytest

from kt import plot, report
from kt.results import COLUMNS, load_all, write_results

SEEDS = range(10)
TWO_LINK_TIMES = [float(t) for t in range(0, 1000, 60)] + [1000.0]


def scratch_rate(t, seed):
    """A rising curve with a seed offset, identical in every condition before the transfer."""
    return 0.05 + 0.4 * t / 1000.0 + 0.01 * (seed - 4.5)


def rows_for(experiment, label, seed, rate, *, robot="two_link", transfer="none", transfer_at=None,
             threshold=None, accuracy=None, reuse=None, times=TWO_LINK_TIMES):
    rows = []
    for t in times:
        after = transfer_at is not None and t >= transfer_at
        at = transfer_at is not None and t == transfer_at  # kt-run's row: the twin's rate before
        rows.append(dict(
            label=label, robot=robot, transfer=transfer, transfer_at=transfer_at,
            threshold=threshold, seed=seed, time=t, reaching_rate=rate(t, seed),
            mean_error=0.02, n_own=int(t), n_transferred=500 if after else 0,
            transfer_accuracy=accuracy if after else None, reuse_fraction=reuse if after else None,
            experiment=experiment, reaching_rate_before_transfer=scratch_rate(t, seed) if at else None,
            mean_error_before_transfer=0.03 if at else None))
    return rows


def transfer_rate(at, lift_at, lift_final, spread=0.0):
    """scratch before ``at``; from ``at`` scratch plus a lift going linearly from ``lift_at`` (at
    the transfer) to ``lift_final`` (at 1000 s), plus ``spread * (seed - 4.5)``."""
    def rate(t, seed):
        if t < at:
            return scratch_rate(t, seed)
        lift = lift_at + (lift_final - lift_at) * (t - at) / (1000.0 - at)
        return scratch_rate(t, seed) + lift + spread * (seed - 4.5)
    return rate


def write_condition(root, experiment, label, rate, seeds=SEEDS, split_seeds=False, **kwargs):
    """One results file for all seeds of a condition (fast), or one per seed as kt-run writes."""
    folder = root / experiment / label.replace(" ", "_")
    if split_seeds:
        for seed in seeds:
            write_results(folder / f"seed{seed}", rows_for(experiment, label, seed, rate, **kwargs))
    else:
        rows = [row for seed in seeds for row in rows_for(experiment, label, seed, rate, **kwargs)]
        write_results(folder, rows, config_hash="test")


def write_fig3(root, lpa_lift_180=0.2, lpa_final_180=0.2, seeds_180=SEEDS):
    """fig3a and fig3b with planted lifts; lpa@180's lift at 180 s is ``lpa_lift_180`` exactly
    on average (per-seed spread 0.01)."""
    for experiment in ("fig3a", "fig3b"):
        write_condition(root, experiment, "scratch", scratch_rate)
    for at in (60.0, 120.0, 180.0, 240.0):
        write_condition(root, "fig3a", f"pa@{at:g}", transfer_rate(at, 0.05, -0.05),
                        transfer="pa", transfer_at=at, accuracy=0.5, reuse=1.0)
        lift, final = (0.2, 0.2 if at > 180 else -0.02)
        if at == 180:
            lift, final = lpa_lift_180, lpa_final_180
        write_condition(root, "fig3b", f"lpa@{at:g}", transfer_rate(at, lift, final, spread=0.01),
                        transfer="lpa", transfer_at=at, accuracy=0.97, reuse=1.0,
                        seeds=seeds_180 if at == 180 else SEEDS)


def claims(frame):
    return {c.key: c for c in report.all_claims(frame)}


@pytest.fixture(scope="module")
def fig3_runs(tmp_path_factory):
    """Paper-like fig3a/fig3b: every LPA transfer lifts by 0.2; late ones keep it, early ones end
    0.02 below scratch; PA lifts by 0.05 and ends 0.05 below scratch."""
    root = tmp_path_factory.mktemp("fig3")
    write_fig3(root)
    return root


@pytest.fixture(scope="module")
def plotted(tmp_path_factory):
    """One kt-plot run over fig3 data with an under-seeded lpa@180 and three corrupt files."""
    runs = tmp_path_factory.mktemp("plotted") / "runs"
    write_fig3(runs, seeds_180=range(7))
    good = (runs / "fig3b" / "scratch" / "results.csv").read_text().splitlines()
    bad = {name: runs / f"bad_{name}" / "results.csv" for name in ("bytes", "column", "truncated")}
    for path in bad.values():
        path.parent.mkdir(parents=True)
    bad["bytes"].write_bytes(bytes(range(256)) * 4)
    # Without its last three columns (experiment, and the two an older kt lacked too).
    bad["column"].write_text("\n".join(",".join(line.split(",")[:-3]) for line in good) + "\n")
    bad["truncated"].write_text("\n".join(good[:5]) + "\n" + good[5][:12] + "\n")
    out = runs.parent / "out"
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = plot.main([str(runs), "--out", str(out)])
    return dict(runs=runs, out=out, code=code, err=err.getvalue(), bad=bad)


def test_paired_difference_recovers_the_planted_lift(fig3_runs):
    frame, _ = report.prepare(load_all([fig3_runs]))
    lift = report.paired_difference(frame, "fig3b", "lpa@180", 180.0)
    spread = 0.01 * np.arange(10) - 0.045
    assert lift.n == 10 and lift.time == 180.0
    assert lift.mean == pytest.approx(0.2)
    assert lift.se == pytest.approx(np.std(spread, ddof=1) / math.sqrt(10))
    # the latest evaluation at or before 200 s is 180 s
    assert report.paired_difference(frame, "fig3b", "lpa@180", 200.0).time == 180.0
    assert report.paired_difference(frame, "fig3b", "lpa@999", 180.0) is None
    stats = report.curve_stats(frame, "fig3b")
    row = stats[(stats["label"] == "scratch") & (stats["time"] == 600.0)].iloc[0]
    assert row["mean"] == pytest.approx(0.05 + 0.24) and row["n"] == 10
    assert row["std"] == pytest.approx(np.std(0.01 * np.arange(10), ddof=1))


def test_claims_reproduced_on_paper_like_data(fig3_runs):
    checked = claims(load_all([fig3_runs]))
    for key in [*"abcdefg", "e'"]:
        assert checked[key].verdict == report.REPRODUCED, (key, checked[key])
    assert "T=60 s: PA's lift 25% of LPA's" in checked["e'"].measured  # 0.05 of 0.2: "slight"
    assert "+0.200 ± 0.010 s.e. (n=10)" in checked["b"].measured
    assert "T=60 s: -0.020 ± 0.010 s.e. (n=10)" in checked["d"].measured
    assert "97.0 ± 0.0 % (n=10)" in checked["g"].measured
    # the three-link and Fig. 5 claims have no data: not measured, never an exception
    for key in ("h", "i", "j", "j'", "k", "l", "m", "n", "n'", "o"):
        assert checked[key].verdict == report.MISSING


def test_the_same_run_found_twice_counts_once(fig3_runs):
    frame = load_all([fig3_runs])
    copy = frame.assign(source_file=frame["source_file"] + ".copy")
    prepared, notes = report.prepare(pd.concat([frame, copy], ignore_index=True))
    assert len(prepared) == len(frame) and len(notes) == 1 and "more than one" in notes[0]
    assert report.paired_difference(prepared, "fig3b", "lpa@180", 180.0).n == 10


def test_a_run_copied_into_two_folders_is_read_twice_plotted_once_and_named(fig3_runs, tmp_path):
    """kt-plot's count and the report's are of the files read; the report names the repeats."""
    import shutil

    for folder in ("a", "b"):
        shutil.copytree(fig3_runs / "fig3b" / "scratch", tmp_path / "runs" / folder)
    out = io.StringIO()
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(out):
        assert plot.main([str(tmp_path / "runs"), "--out", str(tmp_path / "out")]) == 0
    assert out.getvalue().startswith("kt-plot: read 2 results file(s)")
    text = (tmp_path / "out" / "report.md").read_text()
    rows = len(load_all([fig3_runs / "fig3b" / "scratch"]))
    # One folder as a str or a Path, as a notebook passes it (a str was split into characters).
    assert len(load_all(str(fig3_runs / "fig3b" / "scratch"))) == len(load_all(fig3_runs / "fig3b" / "scratch")) == rows
    assert f"Read 2 results file(s) with {rows} evaluation rows" in text
    assert (f"note: {rows} evaluation row(s) appear in more than one results file (fig3b / scratch), "
            "all equal (the same run twice") in text  # a probe took the note for a conflict


def test_runs_of_one_label_with_different_recorded_settings_are_kept_apart(tmp_path):
    """A sweep over a key the label does not show (here transfer.source_data, with explorer.k
    the same) must not average two configurations into one curve, whatever the seeds."""
    science = {"transfer.source_data": "correspondence", "explorer.k": 3}
    for seed, source_data in ((0, "correspondence"), (1, "correspondence"), (0, "uniform"), (1, "uniform")):
        rate = (lambda t, s: 0.1) if source_data == "uniform" else (lambda t, s: 0.5)
        # As kt-run records them: source_spread does nothing with uniform source data, so only
        # the correspondence runs have it; a key some files lack is no difference.
        recorded = {**science, "transfer.source_data": source_data}
        if source_data == "correspondence":
            recorded["transfer.source_spread"] = 0.05
        write_results(tmp_path / source_data / str(seed), rows_for("custom", "lpa@180", seed, rate),
                      meta={"settings": recorded})
    write_results(tmp_path / "same" / "0", rows_for("custom", "pa@180", 0, scratch_rate),
                  meta={"settings": science})
    write_results(tmp_path / "same" / "1", rows_for("custom", "pa@180", 1, scratch_rate),
                  meta={"settings": science})
    prepared, notes = report.prepare(load_all([tmp_path]))
    assert sorted(set(prepared["label"])) == [
        "lpa@180 transfer.source_data=correspondence", "lpa@180 transfer.source_data=uniform", "pa@180"]
    assert report.rate_at(prepared, "custom", "lpa@180 transfer.source_data=uniform", 1000.0)[:3] == (0.1, 0.0, 2)
    assert notes == ["custom / lpa@180 holds runs of 2 configurations, which differ in "
                     "transfer.source_data: kept apart as lpa@180 transfer.source_data=correspondence; "
                     "lpa@180 transfer.source_data=uniform"]
    assert report.prepare(prepared)[0]["label"].tolist() == prepared["label"].tolist()  # idempotent
    # A field only some files have (another kt version) splits nothing.
    write_results(tmp_path / "same" / "2", rows_for("custom", "pa@180", 2, scratch_rate),
                  meta={"settings": {**science, "a.new_field": 1}})
    assert "pa@180" in set(report.prepare(load_all([tmp_path]))[0]["label"])
    # A file without recorded settings (hand-made, or an older kt) leaves its group as it is.
    write_results(tmp_path / "uniform" / "2", rows_for("custom", "lpa@180", 2, lambda t, s: 0.1))
    assert set(report.prepare(load_all([tmp_path]))[0]["label"]) == {"lpa@180", "pa@180"}


def test_runs_that_differ_only_in_duration_make_one_curve(tmp_path):
    """A 300 s scratch run is the first part of the 600 s run of its seed: one scratch curve
    (drawn as the reference), not 'scratch schedule.duration=300' beside '...=600'. A transfer
    run is not, unless transfer.n_source fixes how much it maps (by default the run's length)."""
    short, long = (0.0, 60.0, 120.0, 180.0, 240.0, 300.0), tuple(60.0 * i for i in range(11))
    scratch = {"transfer.method": "none", "explorer.k": 3}
    runs, transfers = tmp_path / "scratch", tmp_path / "transfers"
    for seed in (0, 1):
        for times in (short, long):
            write_results(runs / f"d{times[-1]:g}" / str(seed),
                          rows_for("custom", "scratch", seed, scratch_rate, times=times),
                          meta={"settings": {**scratch, "schedule.duration": times[-1]}})
    write_results(runs / "k5", rows_for("custom", "scratch", 2, scratch_rate, times=long),
                  meta={"settings": {**scratch, "explorer.k": 5, "schedule.duration": 600.0}})
    prepared, notes = report.prepare(load_all([runs]))
    assert sorted(set(prepared["label"])) == ["scratch explorer.k=3", "scratch explorer.k=5"]
    assert not any("schedule.duration" in note for note in notes), notes
    k3 = prepared[prepared["label"] == "scratch explorer.k=3"]
    assert sorted(set(k3["seed"])) == [0, 1] and k3["time"].max() == 600.0
    assert len(k3) == 2 * len(long)  # the short runs' rows are the long runs' own
    without_k5 = report.prepare(load_all([runs / "d300", runs / "d600"]))[0]
    assert set(without_k5["label"]) == {"scratch"}
    # A seed with the short run alone: the later cells are over fewer seeds, and say so.
    write_results(runs / "d300" / "2", rows_for("custom", "scratch", 2, scratch_rate, times=short),
                  meta={"settings": {**scratch, "schedule.duration": 300.0}})
    table = report.experiment_table(report.prepare(load_all([runs / "d300", runs / "d600"]))[0],
                                    "custom", "two_link")
    row = next(line for line in table.splitlines() if line.startswith("| scratch |"))
    assert row.split(" | ")[1] == "3" and row.count("(2 of 3 seeds)") == 5, row  # 360-540 s, final
    assert "| 240 s |" in table and row.split(" | ")[5].count("seeds") == 0, row  # 240 s: all three
    figure = plot.custom_figure(report.prepare(load_all([runs / "d300", runs / "d600"]))[0], "custom", "two_link")
    assert [t.get_text() for t in figure.axes[0].get_legend().get_texts()] == ["scratch (n=2–3)"]
    # A label shorter than the table (its own final, "at 300 s"), one seed shorter still: its
    # own final is over two of its three seeds, and says so too.
    k5 = {**scratch, "explorer.k": 5}
    for seed, times in ((0, short), (1, short), (2, short[:4])):
        write_results(runs / "k5short" / str(seed), rows_for("custom", "scratch", seed, scratch_rate, times=times),
                      meta={"settings": {**k5, "schedule.duration": times[-1]}})
    table = report.experiment_table(report.prepare(load_all([runs / "d600", runs / "k5short"]))[0],
                                    "custom", "two_link")
    row = next(line for line in table.splitlines() if line.startswith("| scratch explorer.k=5 |"))
    assert row.split(" | ")[1] == "3" and row.rstrip(" |").endswith("(2 of 3 seeds), at 300 s"), row
    # A run whose last row is no evaluation time of the longer runs (270 s against every 60 s) is
    # no first part of them: merged, its last point would be its seed's alone.
    odd = (*short[:-1], 270.0)
    write_results(runs / "d270" / "0", rows_for("custom", "scratch", 0, scratch_rate, times=odd),
                  meta={"settings": {**scratch, "schedule.duration": 270.0}})
    assert set(report.prepare(load_all([runs / "d270", runs / "d600"]))[0]["label"]) == {
        "scratch schedule.duration=270", "scratch schedule.duration=600"}
    # ... but a 270 s run of another configuration, which that key keeps apart, splits no lengths.
    write_results(runs / "k5_270", rows_for("custom", "scratch", 0, scratch_rate, times=odd),
                  meta={"settings": {**scratch, "explorer.k": 5, "schedule.duration": 270.0}})
    assert set(report.prepare(load_all([runs / "d300", runs / "d600", runs / "k5_270"]))[0]["label"]) == {
        "scratch explorer.k=3", "scratch explorer.k=5"}
    for n_source, label in ((None, "lpa@60"), (500, "lpa@60 n=500")):
        for times in (short, long):
            write_results(transfers / label / f"d{times[-1]:g}",
                          rows_for("custom", label, 0, scratch_rate, times=times, transfer="lpa"),
                          meta={"settings": {"transfer.method": "lpa", "transfer.n_source": n_source,
                                             "schedule.duration": times[-1]}})
    labels = set(report.prepare(load_all([transfers]))[0]["label"])
    assert labels == {"lpa@60 schedule.duration=300", "lpa@60 schedule.duration=600", "lpa@60 n=500"}


def test_settings_that_differ_past_six_digits_still_get_two_labels(tmp_path):
    for seed, noise in ((0, 0.1234567), (0, 0.1234568)):
        write_results(tmp_path / str(noise), rows_for("custom", "lpa@180", seed, scratch_rate),
                      meta={"settings": {"explorer.noise": noise}})
    labels = set(report.prepare(load_all([tmp_path]))[0]["label"])
    assert labels == {"lpa@180 explorer.noise=0.1234567", "lpa@180 explorer.noise=0.1234568"}


def test_different_runs_under_one_label_are_named(fig3_runs):
    frame = load_all([fig3_runs])
    other = frame.assign(source_file=frame["source_file"] + ".other",
                         reaching_rate=frame["reaching_rate"].where(frame["seed"] != 3, 1.0))
    prepared, notes = report.prepare(pd.concat([frame, other], ignore_index=True))
    assert len(prepared) == len(frame) and len(notes) == 2, notes
    changed = frame[(frame["seed"] == 3) & (frame["reaching_rate"] != 1.0)]
    assert notes[1].startswith(f"{len(changed)} of them differ between the files")
    assert "all equal" not in notes[0]
    assert all(f in notes[1] for f in set(changed["source_file"]))
    assert ".other" in notes[1]


def test_claims_not_reproduced_when_the_lift_is_too_small(tmp_path):
    write_fig3(tmp_path, lpa_lift_180=0.1, lpa_final_180=-0.1)
    checked = claims(load_all([tmp_path]))
    assert checked["b"].verdict == report.NOT_REPRODUCED
    assert "+0.100 ±" in checked["b"].measured
    assert checked["c"].verdict == report.NOT_REPRODUCED  # lpa@180 ends 0.1 below scratch
    assert "T=180 s: -0.100" in checked["c"].measured
    assert checked["a"].verdict == report.REPRODUCED  # still a positive lift everywhere


def test_fig4_and_fig5_claims(tmp_path):
    times = [float(t) for t in range(0, 5000, 60)] + [5000.0]

    def three(rate):
        return lambda t, seed: rate(t, seed)

    def scratch3(t, seed):
        return 0.1 + 0.5 * t / 5000.0 + 0.005 * seed

    def lpa3(lift_at, lift_final):
        return lambda t, seed: scratch3(t, seed) + (
            0.0 if t < 900 else lift_at + (lift_final - lift_at) * (t - 900) / 4100.0)

    common = dict(robot="three_link", times=times, seeds=range(4))
    write_condition(tmp_path, "fig4", "scratch", three(scratch3), **common)
    write_condition(tmp_path, "fig4", "lpa@900", lpa3(0.2, -0.05), transfer="lpa",
                    transfer_at=900.0, accuracy=0.93, reuse=1.0, **common)
    write_condition(tmp_path, "fig5", "scratch", scratch3, **common)
    write_condition(tmp_path, "fig5", "lpa@900", lpa3(0.2, -0.05), transfer="lpa",
                    transfer_at=900.0, accuracy=0.93, reuse=1.0, **common)
    lifts = {0.001: (0.05, 0.01), 0.005: (0.3, 0.02), 0.01: (0.25, 0.01), 0.02: (0.2, -0.01),
             0.05: (0.2, -0.03)}
    for threshold, (lift_at, lift_final) in lifts.items():
        write_condition(tmp_path, "fig5", f"lpa@900 thr={threshold:g}", lpa3(lift_at, lift_final),
                        transfer="lpa", transfer_at=900.0, threshold=threshold, accuracy=1.0,
                        reuse=report.PAPER_REUSE[threshold], **common)
    # A variant at 0.005 m (a remedy on top of the filter), sorted after the preset's label: the
    # claims used whichever came last.
    write_condition(tmp_path, "fig5", "lpa@900 thr=0.005 w=0.5", lpa3(0.0, -0.3), transfer="lpa",
                    transfer_at=900.0, threshold=0.005, accuracy=1.0, reuse=0.826, **common)
    frame, _ = report.prepare(load_all([tmp_path]))
    assert report.threshold_labels(frame, "fig5")[0.005] == "lpa@900 thr=0.005"
    checked = claims(load_all([tmp_path]))
    for key in ("h", "i", "j", "k", "l", "m", "n", "n'", "o"):
        assert checked[key].verdict == report.REPRODUCED, (key, checked[key])
    assert checked["j'"].verdict == report.NOT_REPRODUCED  # 93 % is below the 95 % aim
    crossing = 900 + 0.2 / 0.25 * 4100  # lift 0.2 -> -0.05 crosses zero here
    first_below = min(t for t in times if t > crossing)
    assert f"first below scratch: {first_below:g} s" in checked["i"].measured
    assert checked["a"].verdict == report.MISSING
    text = report.build_report(load_all([tmp_path]))
    assert "| 0.005 | 82.60 % | 82.60 ± 0.00 % (n=4) | yes |" in text
    # The paper puts 0.02 and 0.05 m below "0.005 and 0.01": a 0.01 m that lifts and ends below
    # them (and below 0.001 m's lift) fails claims n, n' and o, which read 0.005 m alone before.
    write_condition(tmp_path, "fig5", "lpa@900 thr=0.01", lpa3(0.04, -0.02), transfer="lpa",
                    transfer_at=900.0, threshold=0.01, accuracy=1.0, reuse=report.PAPER_REUSE[0.01],
                    **common)
    checked = claims(load_all([tmp_path]))
    for key in ("n", "n'", "o"):
        assert checked[key].verdict == report.NOT_REPRODUCED, (key, checked[key])
    assert "0.02 − 0.01 m: +0.010 ± 0.000 s.e. (n=4)" in checked["n"].measured, checked["n"]


def test_negative_transfer_criteria(tmp_path):
    times = [0.0, 600.0, 900.0, 1800.0, 3000.0, 5000.0]
    base = dict(robot="three_link", times=times, transfer="lpa", transfer_at=900.0, reuse=0.8,
                seeds=range(4), split_seeds=True)

    def curve(lift_at, lift_final):
        return lambda t, seed: 0.1 + t / 10000.0 + (
            0.0 if t < 900 else lift_at + (lift_final - lift_at) * (t - 900) / 4100.0)

    write_condition(tmp_path, "negative_transfer", "scratch", curve(0, 0), robot="three_link",
                    times=times, seeds=range(4), split_seeds=True)
    write_condition(tmp_path, "negative_transfer", "lpa@900", curve(0.2, -0.05), **base)
    write_condition(tmp_path, "negative_transfer", report.ORACLE, curve(0.2, 0.05),
                    threshold=0.005, **base)
    write_condition(tmp_path, "negative_transfer", "lpa@900 w=0.3", curve(0.18, 0.0), **base)
    write_condition(tmp_path, "negative_transfer", "lpa@900 forget", curve(0.1, 0.02), **base)
    rows = {r[0]: r for r in report.negative_transfer_rows(report.prepare(load_all([tmp_path]))[0])}
    assert rows["lpa@900 w=0.3"][-4:] == [
        "pass (90%)", "pass (worst +0.000)", "pass (+0.000)", "pass"]
    assert rows["lpa@900 forget"][-4].startswith("fail (50%)")
    assert rows["lpa@900 forget"][-1] == "fail"
    assert rows["lpa@900"][-1] == "—" and rows[report.ORACLE][-1] == "—"


def test_main_writes_figures_and_report(plotted):
    assert plotted["code"] == 0
    figures = plotted["out"] / "figures"
    names = {p.name for p in figures.iterdir()}
    for stem in ("fig2_task_spaces", "fig3a", "fig3b"):
        assert {f"{stem}.png", f"{stem}.pdf"} <= names
        assert (figures / f"{stem}.png").read_bytes()[:4] == b"\x89PNG"
        assert (figures / f"{stem}.pdf").read_bytes()[:4] == b"%PDF"
    assert "fig4a_task_spaces.png" not in names  # no three-link data
    assert not any(name.endswith(".tmp") for name in names)
    for path in (figures / "fig3b.png", plotted["out"] / "report.md"):  # not mkstemp's 0600
        assert stat.S_IMODE(path.stat().st_mode) == plot._file_mode()
    text = (plotted["out"] / "report.md").read_text()
    assert "Read 10 results file(s)" in text  # one per condition, 3 corrupt ones skipped
    assert "| b | LPA transfer at 180 s lifts" in text and "**reproduced**" in text
    assert "### fig3b (two_link)" in text and "| 120 s |" in text and "final (1000 s)" in text
    assert "![fig3b](figures/fig3b.png) `figures/fig3b` (png, pdf)" in text


def test_figures_drawn_in_several_processes_are_those_of_one_and_a_broken_one_is_named(plotted, tmp_path,
                                                                                      monkeypatch):
    """kt-plot --jobs 2 draws its figures in forked processes: the same PNG bytes and report as
    --jobs 1, and a figure that fails is named while the others are written."""
    def run(jobs, name=""):
        out, err = tmp_path / f"jobs{jobs}{name}", io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = plot.main([str(plotted["runs"]), "--out", str(out), "--jobs", str(jobs)])
        return code, out, err.getvalue()

    code1, one, _ = run(1)
    code2, two, _ = run(2)
    assert code1 == code2 == 0
    pngs = sorted(p.name for p in (one / "figures").glob("*.png"))
    assert len(pngs) >= 3 and pngs == sorted(p.name for p in (two / "figures").glob("*.png"))
    assert all((one / "figures" / n).read_bytes() == (two / "figures" / n).read_bytes() for n in pngs)
    assert (one / "report.md").read_text() == (two / "report.md").read_text()

    def broken(frame):
        raise RuntimeError("no ink")
    monkeypatch.setitem(plot.EXPERIMENT_FIGURES, "fig3a", (("fig3a", broken),))
    code, out, err = run(2, "broken")
    assert code == 1 and "kt-plot: error: could not draw fig3a: RuntimeError: no ink" in err
    assert not (out / "figures" / "fig3a.png").exists() and (out / "figures" / "fig3b.png").is_file()
    assert "figures/fig3a" not in (out / "report.md").read_text()


def test_corrupt_files_are_named_and_the_rest_still_plots(plotted):
    for path in plotted["bad"].values():
        assert f"warning: skipping {path}" in plotted["err"]
    assert "Traceback" not in plotted["err"]
    assert (plotted["out"] / "figures" / "fig3b.png").is_file()
    text = (plotted["out"] / "report.md").read_text()
    assert "skipped 3 unusable file(s)" in text and str(plotted["bad"]["truncated"]) in text


def test_files_read_in_several_processes_give_the_rows_and_warnings_of_one(plotted, monkeypatch):
    """kt-plot reads a big sweep in one process per CPU: the frame and the skipped files' warnings
    (three corrupt files among the fig3 runs) must be those of reading in one."""
    from kt import results

    def read(workers):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            frame = load_all([plotted["runs"]], workers=workers)
        return frame, [str(w.message) for w in caught]

    alone, said_alone = read(1)
    monkeypatch.setattr(results, "PARALLEL_FROM", 2)
    monkeypatch.setattr(results, "SHARE_FROM", 3)  # 13 files: 3, 3, 3, 3 and 1
    monkeypatch.setattr(results, "ProcessPoolExecutor", _counting(results.ProcessPoolExecutor))
    shared, said_shared = read(2)
    assert _counting.pools == 1 and alone["source_file"].nunique() == 10  # the processes ran
    pd.testing.assert_frame_equal(shared, alone)
    assert said_shared == said_alone and len(said_alone) == 3


def _counting(pool_class):
    def make(*args, **kwargs):
        _counting.pools += 1
        return pool_class(*args, **kwargs)
    _counting.pools = 0
    return make


def test_a_report_selection_changed_by_its_caller_is_not_what_the_next_caller_gets(fig3_runs):
    """report._select finds which rows a selection holds once per frame, and takes them anew."""
    frame, _ = report.prepare(load_all([fig3_runs]))
    rows = report._select(frame, "fig3b")
    expected = rows.copy()
    rows["reaching_rate"] = -1.0
    pd.testing.assert_frame_equal(report._select(frame, "fig3b"), expected)
    pd.testing.assert_frame_equal(report._select(frame, "fig3b", "two_link", "scratch"),
                                  frame[(frame["experiment"] == "fig3b") & (frame["label"] == "scratch")])
    assert report._select(frame, "fig9").empty and list(report._select(frame, "fig9").columns) == list(frame.columns)
    frame["reaching_rate"] = 0.25  # a column changed in place after a selection shows in the next
    assert (report._select(frame, "fig3b")["reaching_rate"] == 0.25).all()


def test_partial_sweep_warns_about_the_under_seeded_condition(plotted):
    warned = [line for line in plotted["err"].splitlines() if "partial sweep" in line]
    assert len(warned) == 1, warned
    assert "fig3b / lpa@180 has 7 seed(s), fewer than the 10" in warned[0]
    text = (plotted["out"] / "report.md").read_text()
    assert "fig3b / lpa@180 has 7 seed(s)" in text
    with pytest.warns(UserWarning, match="skipping"):
        frame = load_all([plotted["runs"]])
    assert "(n=7)" in claims(frame)["b"].measured


def test_a_word_far_down_a_long_files_number_column_is_one_reason_not_a_dtype_warning(tmp_path):
    """pandas typed a long file's columns chunk by chunk: 'nan' or a word after 60000 empty
    cells gave a DtypeWarning, which kt-plot reported as a skipped file of its own."""
    from kt.results import COLUMNS, ResultsError, read_results

    header = ",".join(COLUMNS)
    def row(t, reuse=""):
        values = {"label": "scratch", "robot": "two_link", "transfer": "none", "seed": "0", "time": str(t),
                  "reaching_rate": "0.5", "mean_error": "0.1", "n_own": "1", "n_transferred": "0",
                  "experiment": "custom", "reuse_fraction": reuse}
        return ",".join(values.get(c, "") for c in COLUMNS)
    path = tmp_path / "results.csv"
    for last, refused in (("nan", False), ("abc", True)):
        path.write_text("\n".join([header] + [row(t) for t in range(60000)] + [row(60000, last)]) + "\n")
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no warning of pandas' at all
            if refused:
                with pytest.raises(ResultsError, match="column 'reuse_fraction' holds values that are not numbers"):
                    read_results(path)
            else:
                assert read_results(path)["reuse_fraction"].isna().all()


def test_a_cut_short_results_file_is_named_and_skipped(tmp_path):
    from kt.results import COLUMNS, ResultsError, read_results, write_results

    rows = [{c: None for c in COLUMNS} | {"label": "scratch", "seed": 0, "time": float(t), "reaching_rate": 0.5,
                                          "mean_error": 0.1, "experiment": "custom",
                                          "mean_error_before_transfer": 0.25} for t in range(3)]
    path = write_results(tmp_path, rows, config_hash="test")
    assert len(read_results(path)) == 3
    whole = path.read_text()
    path.write_text(whole[:whole.rindex("\n", 0, len(whole) - 1) + 1])  # its last row gone
    with pytest.raises(ResultsError, match=r"holds 2 rows but results.json beside it records 3"):
        read_results(path)
    path.write_text(whole[:len(whole) - 8])  # the last row cut in the middle
    with pytest.raises(ResultsError, match=r"line 4 has \d+ fields, the header \d+"):
        read_results(path)
    # Cut inside the last field (0.25 read 0.), or edited by hand within range: the checksum
    # results.json recorded tells.
    assert whole.endswith(",0.25\n")
    for damaged in (whole[:-4], whole.replace("0.5,0.1", "0.9,0.1", 1)):
        path.write_text(damaged)
        with pytest.raises(ResultsError, match=r"its bytes differ from the checksum results.json beside it"):
            read_results(path)
    path.write_bytes(whole.replace("\n", "\r\n").encode())  # a copy through Windows: the same rows
    assert len(read_results(path)) == 3
    # An older kt's results.json has no checksum: a missing final newline still tells the cut.
    record = json.loads((tmp_path / "results.json").read_text())
    del record["sha256"]
    (tmp_path / "results.json").write_text(json.dumps(record))
    path.write_text(whole[:-4])
    with pytest.raises(ResultsError, match=r"its last line has no end \(truncated file\)"):
        read_results(path)
    path.write_text(whole)
    assert len(read_results(path)) == 3
    # A results.json that is not kt-run's record (bad JSON, a list, null) turned every check off:
    # an edited rate was plotted as real.
    path.write_text(whole.replace("0.5,0.1", "0.9,0.1", 1))
    for text in ('{"sha256": ', "[1, 2]", "null"):
        (tmp_path / "results.json").write_text(text)
        with pytest.raises(ResultsError, match=r"the results.json beside it is not the record kt-run "
                                               r"writes .* cannot be checked against it"):
            read_results(path)
    (tmp_path / "results.json").unlink()  # no record at all: a hand-made file, read as it is
    assert len(read_results(path)) == 3
    # A seed kt-run cannot have run, and a row given twice, are not read as runs.
    header, first, *rest = whole.splitlines(keepends=True)
    seed_at = header.split(",").index("seed")
    half = first.split(",")
    half[seed_at] = "0.5"
    path.write_text(header + ",".join(half) + "".join(rest))
    with pytest.raises(ResultsError, match=r"column 'seed' holds 0.5, not a whole number"):
        read_results(path)
    for seed, ok in (("9223372036854775807", True), ("9223372036854775808", False)):
        half[seed_at] = seed  # kt-run runs seeds up to 2**63 - 1
        path.write_text(header + ",".join(half) + "".join(rest))
        if ok:
            assert read_results(path)["seed"].iloc[0] == 2**63 - 1
        else:
            with pytest.raises(ResultsError, match=rf"column 'seed' holds .*, not a whole number"):
                read_results(path)
    rate_at = header.split(",").index("reaching_rate")
    other = first.split(",")
    other[rate_at] = "0.75"  # the same label, seed and time with another rate
    path.write_text(header + first + ",".join(other) + "".join(rest))
    with pytest.raises(ResultsError, match=r"1 row\(s\) repeat the label, seed and time of another row"):
        read_results(path)
    # A row without a mean error names that column, not four others.
    path.write_text(whole.replace("0.5,0.1", "0.5,", 1))
    with pytest.raises(ResultsError, match=r"1 row\(s\) lack a value of mean_error \("):
        read_results(path)


@pytest.mark.parametrize("column, value, allowed", [
    ("reaching_rate", 1.7, "outside [0, 1]"), ("reaching_rate", -0.3, "outside [0, 1]"),
    ("mean_error", -0.01, "outside >= 0"), ("n_own", -5, "outside >= 0"),
    ("transfer_accuracy", 1.2, "outside [0, 1]"), ("reaching_rate_before_transfer", 1.5, "outside [0, 1]"),
    ("mean_error_before_transfer", -0.2, "outside >= 0"),
])
def test_a_value_kt_run_never_writes_makes_the_file_unusable(tmp_path, column, value, allowed):
    rows = rows_for("custom", "lpa@180", 0, scratch_rate, accuracy=0.9, reuse=1.0, transfer_at=180.0)
    rows[-1][column] = value
    write_results(tmp_path, rows)
    from kt.results import ResultsError, read_results

    with pytest.raises(ResultsError, match=f"column '{column}' holds {value:g}, {re.escape(allowed)}"):
        read_results(tmp_path / "results.csv")


def test_figures_of_an_earlier_plot_in_the_same_folder_are_named(fig3_runs, tmp_path, capsys):
    (tmp_path / "out" / "figures").mkdir(parents=True)
    (tmp_path / "out" / "figures" / "fig4b.png").write_bytes(b"an earlier plot's")
    assert plot.main([str(fig3_runs), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "also holds 1 figure file(s) this run did not write (an earlier kt-plot's?): fig4b.png" in err
    assert plot.main([str(fig3_runs), "--out", str(tmp_path / "fresh")]) == 0
    assert "did not write" not in capsys.readouterr().err


def test_a_file_that_is_no_csv_is_named_as_such(fig3_runs, capsys):
    meta = next(fig3_runs.rglob("results.json"))
    assert plot.main([str(meta), "--out", str(fig3_runs.parent / "json_out")]) == 2
    assert f"{meta}: not a results CSV" in capsys.readouterr().err


def test_no_usable_file_exits_2(tmp_path, capsys):
    bad = tmp_path / "runs" / "results.csv"
    bad.parent.mkdir()
    bad.write_text("not,a,results,file\n1,2,3,4\n")
    assert plot.main([str(tmp_path / "runs"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "error:" in err and "Traceback" not in err
    assert plot.main([str(tmp_path / "empty"), "--out", str(tmp_path / "out")]) == 2
    assert "error:" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_jobs_below_one_is_one_sentence_and_writes_nothing(fig3_runs, tmp_path, capsys):
    assert plot.main([str(fig3_runs), "--out", str(tmp_path / "out"), "--jobs", "0"]) == 2
    assert capsys.readouterr().err == ("kt-plot: error: --jobs 0 is not allowed: give a number of "
                                       "processes, 1 or more\n")
    assert not (tmp_path / "out").exists()


def test_out_pointing_at_an_input_is_refused(fig3_runs, capsys):
    target = fig3_runs / "fig3b" / "scratch" / "results.csv"
    before = target.read_bytes()
    assert plot.main([str(fig3_runs), "--out", str(target)]) == 2
    assert "refusing" in capsys.readouterr().err
    assert target.read_bytes() == before
    assert plot.main([str(fig3_runs), "--out", str(target.with_name("results.json"))]) == 2
    assert "refusing" in capsys.readouterr().err
    assert not list(fig3_runs.rglob("report.md"))


def test_an_out_folder_that_cannot_be_made_is_one_sentence(fig3_runs, capsys):
    """--out /proc/foo printed an error per figure, then one for report.md."""
    assert plot.main([str(fig3_runs), "--out", "/proc/kt-plot-test"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == ["kt-plot: error: cannot write into --out /proc/kt-plot-test: No such file or "
                     "directory; give a folder this user can create or write into"], lines
    # An --out that exists but whose figures/ cannot be made (or written) is one sentence too.
    assert plot.main([str(fig3_runs), "--out", "/proc"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("kt-plot: error: cannot write into --out /proc:"), lines


def test_a_short_runs_table_has_a_column_at_its_transfer(tmp_path):
    """The two-link table had a column every 120 s whatever the duration: a 300 s run with its
    transfer at 180 s had 120 s, 240 s and final, and no column at the transfer."""
    times = tuple(30.0 * i for i in range(11))
    write_condition(tmp_path, "custom", "scratch", scratch_rate, times=times)
    write_condition(tmp_path, "custom", "lpa@180", scratch_rate, transfer="lpa", transfer_at=180.0, times=times)
    table = report.experiment_table(report.prepare(load_all([tmp_path]))[0], "custom", "two_link")
    header = table.splitlines()[0]
    assert "| 60 s | 120 s | 180 s | 240 s | final (300 s) |" in header, header


def test_evaluations_a_millisecond_apart_are_not_averaged_as_seeds(tmp_path):
    """rate_at matched times with np.isclose's relative tolerance (1e-5: 1.2 ms at 120 s, 1 s at
    1e5 s), so one run's evaluations at 119.999, 120 and 120.001 s read as three seeds."""
    times = (0.0, 119.999, 120.0, 120.001, 200.0)
    write_condition(tmp_path, "custom", "scratch", lambda t, seed: t / 1000.0, seeds=[0], times=times)
    frame = report.prepare(load_all([tmp_path]))[0]
    mean, sd, n, actual = report.rate_at(frame, "custom", "scratch", 120.0)
    assert (mean, n, actual) == (pytest.approx(0.12), 1, 120.0) and math.isnan(sd)


def test_report_without_any_known_experiment(tmp_path):
    write_condition(tmp_path, "custom", "scratch", scratch_rate)
    text = report.build_report(load_all([tmp_path]))
    assert "### custom (two_link)" in text
    # Each claims section without any of its presets' runs is one line, not a table of gaps.
    for line in ("not measured (data missing): no fig3a or fig3b results", "no fig4 results",
                 "no fig5 results", "no fig4_uniform results", "no negative_transfer results"):
        assert line in text, line
    assert "| claim |" not in text and text.count(report.MISSING) == 5
    # fig3b runs the claims cannot use (another tolerance) are no "no fig3b results".
    write_results(tmp_path / "tol", rows_for("fig3b", "scratch", 0, scratch_rate),
                  meta={"settings": {"evaluation.tolerance": 0.02}})
    text = report.build_report(load_all([tmp_path]))
    assert "no fig3a or fig3b results" not in text and "missing: no fig3b results" in text
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        jobs = dict(plot.figure_jobs(report.prepare(load_all([tmp_path]))[0]))
    assert "custom_two_link" in jobs and "fig2_task_spaces" in jobs


def test_a_robot_of_the_command_line_gets_the_task_spaces_its_runs_recorded(tmp_path, capsys):
    """robot.name=short2 with lengths given on the command line has no conf/robot file: it got
    no task-space figure ("unknown robot"); the figure now shows the arms results.json recorded,
    those of the most runs when they differ (with a warning)."""
    arms = {"robot.source.lengths": [0.5, 0.5], "robot.source.joint_limits": [[-1.0, 0.0], [0.4, 2.9]],
            "robot.target.joint_limits": [[-1.0, 0.0], [0.4, 2.9]]}
    for seed, lengths in ((0, [0.6, 0.6]), (1, [0.6, 0.6]), (2, [0.3, 0.2])):
        write_results(tmp_path / str(seed), rows_for("custom", "lpa@180", seed, scratch_rate, robot="short2"),
                      meta={"settings": {**arms, "robot.target.lengths": lengths}})
    frame = report.prepare(load_all([tmp_path]))[0]
    figure = dict(plot.figure_jobs(frame))["task_spaces_short2"]()
    labels = [text.get_text() for legend in figure.legends for text in legend.get_texts()]
    assert labels == ["source (links 0.5, 0.5 m)", "target (links 0.6, 0.6 m)"]
    assert ("recorded 2 different arm pairs; task_spaces_short2 shows the one of the most runs "
            "(2 results file(s))") in capsys.readouterr().err
    # Runs without transfer record no source arm: the target's task space alone.
    write_results(tmp_path / "scratch_only", rows_for("custom", "scratch", 0, scratch_rate, robot="solo"),
                  meta={"settings": {"robot.target.lengths": [0.6, 0.6],
                                     "robot.target.joint_limits": [[-1.0, 0.0], [0.4, 2.9]]}})
    solo = dict(plot.figure_jobs(report.prepare(load_all([tmp_path / "scratch_only"]))[0]))["task_spaces_solo"]()
    assert [t.get_text() for legend in solo.legends for t in legend.get_texts()] == ["target (links 0.6, 0.6 m)"]
    # Transfer runs of one pair beside scratch runs of another target: the figure shows the pair,
    # and says the other target is there (scratch runs were not counted).
    write_results(tmp_path / "mixed" / "lpa", rows_for("custom", "lpa@180", 0, scratch_rate, robot="mix"),
                  meta={"settings": {**arms, "robot.target.lengths": [0.4, 0.4]}})
    write_results(tmp_path / "mixed" / "scratch", rows_for("custom", "scratch", 0, scratch_rate, robot="mix"),
                  meta={"settings": {"robot.target.lengths": [0.6, 0.6],
                                     "robot.target.joint_limits": [[-1.0, 0.0], [0.4, 2.9]]}})
    capsys.readouterr()
    dict(plot.figure_jobs(report.prepare(load_all([tmp_path / "mixed"]))[0]))["task_spaces_mix"]()
    assert ("recorded 2 different target arms; task_spaces_mix shows the one of its transfer runs "
            "(1 results file(s))") in capsys.readouterr().err
    # Files without recorded arms fall back on conf/robot/NAME.yaml, or name the robot unknown.
    write_results(tmp_path / "old", rows_for("custom", "lpa@180", 0, scratch_rate, robot="other"))
    assert dict(plot.figure_jobs(report.prepare(load_all([tmp_path / "old"]))[0]))["task_spaces_other"]() is None
    assert "no task-space figure for robot 'other': unknown robot" in capsys.readouterr().err


def test_the_legend_keeps_off_low_curves_and_one_seed_is_singular(tmp_path):
    """A fixed lower-right legend covered the ends (the final values) of curves that stay low."""
    for label, level in (("scratch", 0.10), ("lpa@180", 0.18), ("pa@180", 0.14)):
        write_results(tmp_path / label, rows_for("custom", label, 0, lambda t, s, v=level: v * t / 1000))
    frame = report.prepare(load_all([tmp_path]))[0]
    figure = plot.custom_figure(frame, "custom", "two_link")
    figure.canvas.draw()
    ax = figure.axes[0]
    legend = ax.get_legend()
    assert legend.get_title().get_text().startswith("mean of 1 seed, ")
    box = legend.get_window_extent()
    for line in ax.get_lines():  # the last fifth of each curve
        for x, y in line.get_xydata()[-len(line.get_xydata()) // 5:]:
            assert not box.contains(*ax.transData.transform((x, y))), f"the legend covers {line.get_label()}"


def test_every_column_is_written():
    assert set(rows_for("custom", "scratch", 0, scratch_rate)[0]) == set(COLUMNS)


def test_same_cells_compares_an_older_files_columns_cell_for_cell():
    from kt.results import COLUMNS, ADDED_COLUMNS, results_text, same_cells

    assert same_cells(b"a,b\n1,2\n", b"a,b,c\n1,2,3\n") == (True, ["c"])
    assert same_cells(b"a,b\n1,2\n", b"b,a,c\n2,1,3\n") == (True, ["c"])  # by name, not place
    assert same_cells(b"a,b\n1,2\n", b"a\n1\n") == (False, [])  # a column gone
    assert same_cells(b"a,b\n1,2\n", b"a,b,c\n1,2\n") == (False, ["c"])  # a ragged row
    assert same_cells(b"a,b\n1,2\n", b"a,b,c\n1,3,3\n")[0] is False
    assert same_cells(b"a,b\n1,2\n", b"a,b\n1,2\n1,2\n")[0] is False  # another row count
    # Rows made without the two added columns (a script of an older kt's days) still write.
    row = {c: None for c in COLUMNS if c not in ADDED_COLUMNS} | {"label": "x", "seed": 0, "time": 0.0}
    assert results_text([row]).splitlines()[1].endswith(",,")


def test_same_science_script_tells_identical_from_changed_and_missing_results(tmp_path):
    import sys
    from pathlib import Path

    import forked_run

    script = Path(__file__).resolve().parents[1] / "scripts" / "same_science.py"
    for name in ("old", "new"):
        for job in ("a", "b"):
            path = tmp_path / name / "runs" / "fig3b" / job / "results.csv"
            path.parent.mkdir(parents=True)
            path.write_text(f"time,reaching_rate\n0,0.{job == 'a' and 1 or 2}\n")

    def run():
        done = forked_run.run([sys.executable, script, tmp_path / "old", tmp_path / "new"])
        return done.returncode, done.stdout

    assert run() == (0, "same_science: 2 of 2 results.csv byte-identical\n")
    # A kt that records more: the old columns the same, cell for cell, and the added one named.
    b = tmp_path / "new" / "runs" / "fig3b" / "b" / "results.csv"
    b.write_text("time,reaching_rate,extra\n0,0.2,7\n")
    assert run() == (0, "same_science: 2 of 2 results.csv identical in the old files' columns, "
                        "every cell; the new files add extra\n")
    b.write_text("time,reaching_rate,extra\n0,0.25,7\n")
    assert run()[0] == 1
    b.write_text("time,extra\n0,7\n")  # an old column gone
    code, out = run()
    assert code == 1 and "differs: runs/fig3b/b/results.csv" in out
    b.write_text("time,reaching_rate\r\n0,0.2\r\n")  # the same cells, other bytes, no column added
    code, out = run()
    assert code == 1 and "differs: runs/fig3b/b/results.csv" in out
    (tmp_path / "new" / "runs" / "fig3b" / "b" / "results.csv").write_text("time,reaching_rate\n0,0.3\n")
    code, out = run()
    assert code == 1 and "differs: runs/fig3b/b/results.csv" in out
    (tmp_path / "new" / "runs" / "fig3b" / "a" / "results.csv").unlink()
    code, out = run()
    assert code == 1 and "missing:" in out and "0 of 2" in out


def test_a_mistyped_directory_is_an_error_not_a_silent_gap(fig3_runs, tmp_path, capsys):
    out = tmp_path / "out"
    assert plot.main([str(fig3_runs), str(tmp_path / "nonexist"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "error: no such directory: " in err and "nonexist" in err, err
    assert not out.exists()


def test_a_report_that_cannot_be_written_is_one_line(fig3_runs, tmp_path, capsys):
    (tmp_path / "out" / "report.md").mkdir(parents=True)
    assert plot.main([str(fig3_runs), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "report.md" in err, err


def test_rate_at_gives_the_mean_and_the_sample_standard_deviation():
    frame = pd.DataFrame({"experiment": "fig3b", "robot": "two_link", "label": "scratch",
                          "seed": [0, 1, 2] * 2, "time": [60.0] * 3 + [120.0] * 3,
                          "reaching_rate": [0.1, 0.2, 0.3, 0.5, 0.5, 0.5]})
    mean, sd, n, when = report.rate_at(frame, "fig3b", "scratch", 90.0)  # the latest at or before
    assert (n, when) == (3, 60.0)
    assert mean == pytest.approx(0.2) and sd == pytest.approx(0.1)  # ddof=1: sqrt(0.02 / 2)
    assert report.rate_at(frame, "fig3b", "scratch", 120.0)[3] == 120.0
    assert report.rate_at(frame, "fig3b", "scratch", 180.0) is None  # past the run's end


def test_a_shorter_run_shows_no_value_at_the_longer_runs_end(tmp_path):
    """A 500 s scratch run beside a 1000 s transfer run: its last value is not carried to 1000 s."""
    short = [row for row in rows_for("custom", "scratch", 0, scratch_rate) if row["time"] <= 500]
    write_results(tmp_path / "short", short)
    write_results(tmp_path / "long", rows_for("custom", "lpa@180", 0, transfer_rate(180, 0.2, 0.2),
                                              transfer="lpa", transfer_at=180.0))
    frame, _ = report.prepare(load_all([tmp_path]))
    assert report.rate_at(frame, "custom", "scratch", 1000.0) is None
    assert report.paired_difference(frame, "custom", "lpa@180", 1000.0) is None
    assert report.paired_difference(frame, "custom", "lpa@180", 480.0).n == 1
    table = report.experiment_table(frame, "custom", "two_link")
    scratch_row = next(line for line in table.splitlines() if line.startswith("| scratch "))
    header = [cell.strip() for cell in table.splitlines()[0].split("|")]
    cells = [cell.strip() for cell in scratch_row.split("|")]
    assert cells[header.index("960 s")] == "—"  # no value carried past its end
    # The final (1000 s) column: not the 1000 s value it does not have, but its own final, timed.
    assert cells[header.index("final (1000 s)")] == "0.197 (1 seed), at 480 s"


def test_a_curves_step_row_has_the_before_values_mean_and_spread():
    stats = pd.DataFrame({"label": ["a", "a", "a", "b"], "time": [120.0, 0.0, 60.0, 60.0],
                          "mean": [0.5, 0.0, 0.4, 0.3], "std": [0.05, 0.0, 0.04, 0.03], "n": [3, 3, 3, 3]})
    before = pd.DataFrame({"label": ["a", "b"], "time": [60.0, 60.0], "mean": [0.1, 0.2],
                           "std": [0.01, 0.02], "n": [3, 2]})  # b: not every seed has it
    out = plot._with_transfer_steps(stats, before)
    a = out[out["label"] == "a"]
    assert a["time"].tolist() == [0.0, 60.0, 60.0, 120.0]
    assert a["mean"].tolist() == [0.0, 0.1, 0.4, 0.5] and a["std"].tolist() == [0.0, 0.01, 0.04, 0.05]
    assert out[out["label"] == "b"]["mean"].tolist() == [0.3]


def test_the_experiment_table_gives_each_runs_step_at_its_transfer(fig3_runs):
    """The step within each run (after the transfer less just before it), mean ± s.d. over seeds:
    the planted lift of 0.2 with a per-seed spread of 0.01 * (seed - 4.5)."""
    frame, _ = report.prepare(load_all([fig3_runs]))
    lines = report.experiment_table(frame, "fig3b", "two_link").splitlines()
    header = [cell.strip() for cell in lines[0].split("|")]
    cells = {row.split("|")[1].strip(): [c.strip() for c in row.split("|")] for row in lines[2:]}
    where = header.index("step at the transfer")
    spread = np.std(0.01 * np.arange(10), ddof=1)
    assert cells["lpa@180"][where] == f"+0.200 ± {spread:.3f}" and cells["scratch"][where] == "—"
    older = frame.drop(columns=["reaching_rate_before_transfer"])  # results of an older kt
    assert "step at the transfer" not in report.experiment_table(older, "fig3b", "two_link")


def test_fig3b_draws_each_conditions_mean_curve_over_the_seeds(fig3_runs):
    frame, _ = report.prepare(load_all([fig3_runs]))
    ax = plot.fig3b(frame).axes[0]
    lines = {line.get_label(): line for line in ax.get_lines() if not line.get_label().startswith("_")}
    assert set(lines) == set(report.conditions(frame, "fig3b").index)
    for label, line in lines.items():
        rows = frame[(frame["experiment"] == "fig3b") & (frame["label"] == label)]
        mean = rows.groupby("time")["reaching_rate"].mean()
        before = rows.groupby("time")["reaching_rate_before_transfer"].mean().dropna()
        # At the transfer the curve steps up at once, from the model before it to the one after.
        x, y = [], []
        for t, value in mean.items():
            if t in before.index:
                x.append(t), y.append(before[t])
            x.append(t), y.append(value)
        assert len(x) == len(mean) + (label != report.REFERENCE)
        np.testing.assert_allclose(line.get_xdata(), x)
        np.testing.assert_allclose(line.get_ydata(), y)
    assert lines[report.REFERENCE].get_color() == "black"
    step = lines["lpa@180"]
    at = np.flatnonzero(step.get_xdata() == 180.0)
    assert len(at) == 2 and step.get_ydata()[at[1]] - step.get_ydata()[at[0]] == pytest.approx(0.2)


def test_results_of_an_older_kt_without_the_before_transfer_columns_plot_as_a_slope(tmp_path):
    """A results.csv written before the two columns existed reads with them empty; its curve
    goes straight from one evaluation to the next. So does a mean whose seeds do not all have
    the value (one seed's file from an older kt): a step there would be a false one."""
    from kt.results import ADDED_COLUMNS, read_results

    write_condition(tmp_path, "custom", "lpa@180", transfer_rate(180.0, 0.2, 0.2), transfer="lpa",
                    transfer_at=180.0, seeds=range(2), split_seeds=True)
    older = tmp_path / "custom" / "lpa@180" / "seed1"
    lines = (older / "results.csv").read_text().splitlines()
    (older / "results.csv").write_text(
        "\n".join(",".join(line.split(",")[:-len(ADDED_COLUMNS)]) for line in lines) + "\n")
    (older / "results.json").unlink()  # its checksum is of the longer file
    frame = read_results(older / "results.csv")
    assert frame[list(ADDED_COLUMNS)].isna().all().all() and len(frame) == len(lines) - 1

    def times(frame):
        line = next(l for l in plot.learning_curves(frame, "custom", "t").axes[0].get_lines()
                    if l.get_label() == "lpa@180")
        return list(line.get_xdata())

    both, _ = report.prepare(load_all([tmp_path]))
    assert times(both) == TWO_LINK_TIMES
    alone, _ = report.prepare(load_all([tmp_path / "custom" / "lpa@180" / "seed0"]))
    assert times(alone).count(180.0) == 2


def test_runs_of_one_label_written_by_other_kt_code_are_named_in_a_note(tmp_path):
    """A rerun after kt changed skips finished jobs (their config is the same), so a curve can mix
    runs of two versions of kt's code without a word (seeding changed for PA, 2026-12-17)."""
    for seed, sources in ((0, "aaaa"), (1, "aaaa")):
        write_results(tmp_path / "same" / str(seed), rows_for("custom", "pa@180", seed, scratch_rate),
                      meta={"kt": {"version": "x", "sources": sources}})
    assert not any("versions of kt's code" in n for n in report.prepare(load_all([tmp_path]))[1])
    write_results(tmp_path / "same" / "2", rows_for("custom", "pa@180", 2, scratch_rate),
                  meta={"kt": {"version": "x", "sources": "bbbb"}})
    write_results(tmp_path / "old" / "3", rows_for("custom", "pa@180", 3, scratch_rate))  # no record
    notes = report.prepare(load_all([tmp_path]))[1]
    assert [n for n in notes if "versions of kt's code" in n] == [
        "custom / pa@180 holds runs written by 2 versions of kt's code (results.json kt.sources): "
        "kt-run skips a finished job after the code changes, so if a change altered results, rerun "
        "the label in a fresh folder"]
    # The same for a class of one's own whose module changed between runs of one label.
    for seed, digest in ((0, "cccc"), (1, "dddd")):
        write_results(tmp_path / "mine" / str(seed), rows_for("custom", "mine@180", seed, scratch_rate),
                      meta={"kt": {"version": "x", "sources": "aaaa", "classes": {"m.Mine": digest}}})
    notes = report.prepare(load_all([tmp_path]))[1]
    assert [n for n in notes if "classes of one's own" in n] == [
        "custom / mine@180 holds runs written by 2 versions of its classes of one's own (results.json "
        "kt.classes): kt-run skips a finished job after the code changes, so if a change altered "
        "results, rerun the label in a fresh folder"]


def test_a_paper_preset_run_on_another_robot_is_kept_out_of_the_papers_figure_and_claims(tmp_path):
    """`kt-run -m experiment=fig3b robot.name=long ...` beside the two-link sweep: fig3b's curves
    and the Fig. 3 claims averaged both robots (and said "mean of 10 seeds" over 20 runs)."""
    write_fig3(tmp_path / "paper")
    alone = claims(load_all([tmp_path / "paper"]))
    for label, rate in (("scratch", lambda t, s: 0.9), ("lpa@180", lambda t, s: 0.1)):
        write_condition(tmp_path / "long", "fig3b", label, rate, robot="long",
                        transfer="none" if label == "scratch" else "lpa",
                        transfer_at=None if label == "scratch" else 180.0)
    frame, notes = report.prepare(load_all([tmp_path]))
    both = claims(frame)
    assert {k: (c.measured, c.verdict) for k, c in both.items()} == \
        {k: (c.measured, c.verdict) for k, c in alone.items()}
    assert any("fig3b holds runs of robot long" in note for note in notes)
    stems = [stem for stem, _ in plot.figure_jobs(frame)]
    assert stems.count("fig3b") == 1 and "fig3b_long" in stems
    build = dict(plot.figure_jobs(frame))
    ax = build["fig3b"]().axes[0]
    scratch = next(line for line in ax.get_lines() if line.get_label() == "scratch")
    two_link = frame[(frame["experiment"] == "fig3b") & (frame["robot"] == "two_link") & (frame["label"] == "scratch")]
    np.testing.assert_allclose(scratch.get_ydata(), two_link.groupby("time")["reaching_rate"].mean())
    long_ax = build["fig3b_long"]().axes[0]
    assert {line.get_label() for line in long_ax.get_lines() if not line.get_label().startswith("_")} == \
        {"scratch", "lpa@180"}


def test_the_reaching_tolerance_runs_used_is_shown_and_other_tolerances_stay_out_of_the_claims(tmp_path):
    """`kt-run -m evaluation.tolerance=0.03 ...`: the axes and the report said 0.01 m, and the
    claims compared 3 cm rates and accuracies with the paper's 1 cm numbers."""
    for tolerance in (0.01, 0.03):
        root = tmp_path / f"tol{tolerance:g}"
        write_fig3(root)
        for results in root.rglob("results.csv"):  # as kt-run records them: the settings too
            write_results(results.parent, load_all([results]).drop(columns=["source_file", "settings"])
                          .to_dict("records"), config_hash="test",
                          meta={"settings": {"evaluation.tolerance": tolerance}})
    paper = claims(load_all([tmp_path / "tol0.01"]))
    wide, notes = report.prepare(load_all([tmp_path / "tol0.03"]))
    assert report.tolerance_text(wide, "fig3b") == "0.03 m"
    assert plot.fig3b(wide).axes[0].get_ylabel() == "reaching rate (error ≤ 0.03 m)"
    assert "Reaching rate within 0.03 m" in report.build_report(load_all([tmp_path / "tol0.03"]))
    assert any("fig3b holds runs with evaluation.tolerance=0.03 m" in note for note in notes)
    assert paper["b"].verdict == report.REPRODUCED
    assert all(c.verdict == report.MISSING for c in claims(wide).values())
    both, _ = report.prepare(load_all([tmp_path]))
    assert report.tolerance_text(both, "fig3b") == "0.01 / 0.03 m"
    # Mixed, the 3 cm runs are variants of the presets' conditions (`lpa@180
    # evaluation.tolerance=0.03`) and the claims are those of the 1 cm runs alone.
    assert "lpa@180 evaluation.tolerance=0.03" in set(both["label"]) and "lpa@180" in set(both["label"])
    assert {k: (c.measured, c.verdict) for k, c in claims(both).items()} == \
        {k: (c.measured, c.verdict) for k, c in paper.items()}


def test_runs_that_differ_from_their_presets_condition_are_variants_not_the_papers_runs(tmp_path):
    """`kt-run -m experiment=fig3b explorer.k=5` beside the paper's sweep, or alone: its runs
    carry the preset's labels, so fig3b's curves and the Fig. 3 claims took k=5 runs for the
    paper's (alone, silently). They are now named by what differs from the preset."""
    from kt.config import preset_settings

    def record(root, change):
        for results in root.rglob("results.csv"):
            rows = load_all([results])
            label = rows["label"].iloc[0]
            science = {**preset_settings(rows["experiment"].iloc[0])[label], **change}
            write_results(results.parent, rows.drop(columns=["source_file", "settings"]).to_dict("records"),
                          config_hash="test", meta={"settings": science})

    write_fig3(tmp_path / "paper")
    record(tmp_path / "paper", {})
    write_fig3(tmp_path / "k5", lpa_lift_180=0.01)  # k=5 runs: lpa@180 barely lifts
    record(tmp_path / "k5", {"explorer.k": 5})
    paper = claims(load_all([tmp_path / "paper"]))
    assert paper["b"].verdict == report.REPRODUCED
    frame, notes = report.prepare(load_all([tmp_path]))
    assert {"lpa@180", "lpa@180 explorer.k=5", "scratch", "scratch explorer.k=5"} <= set(frame["label"])
    assert any(note.startswith("fig3b / lpa@180 holds runs that differ from the preset's condition in "
                               "explorer.k: kept apart as lpa@180; lpa@180 explorer.k=5") for note in notes)
    assert {k: c.measured for k, c in claims(load_all([tmp_path])).items()} == \
        {k: c.measured for k, c in paper.items()}
    alone = claims(load_all([tmp_path / "k5"]))  # only variants: no paper runs to check
    assert all(c.verdict == report.MISSING for c in alone.values()), alone  # g took lpa@180 explorer.k=5
    # The preset's scratch beside k=5 transfers: no k=5 transfer is set against the k=3 scratch.
    (tmp_path / "k5" / "fig3b" / "scratch" / "results.csv").unlink()
    mixed = claims(load_all([tmp_path / "paper" / "fig3b" / "scratch", tmp_path / "k5"]))
    assert all(c.verdict == report.MISSING for c in mixed.values()), mixed
    twice, _ = report.prepare(report.prepare(load_all([tmp_path / "k5"]))[0])
    assert twice["variant"].all()  # a second prepare keeps the flag
    _, notes = report.prepare(load_all([tmp_path / "k5"]))
    assert any(note.endswith("kept apart as lpa@180 explorer.k=5 (none of them is the preset's own, "
                             "so the claims have none)") for note in notes)


def test_a_partial_sweep_is_counted_per_robot_and_names_it(tmp_path):
    """Two robots in one experiment: seeds were counted over both, and the notes did not say which."""
    write_condition(tmp_path, "custom", "lpa@180", scratch_rate, seeds=range(3), robot="a")
    write_condition(tmp_path / "b", "custom", "lpa@180", scratch_rate, seeds=range(1), robot="b")
    write_condition(tmp_path / "b", "custom", "scratch", scratch_rate, seeds=range(2), robot="b")
    frame, _ = report.prepare(load_all([tmp_path]))
    assert report.under_seeded(frame) == [("custom (b)", "lpa@180", 1, 2)]


def test_long_curve_names_put_the_legend_beside_the_axes(tmp_path):
    """Variant labels covered most of the curves with the legend inside the axes."""
    for label in ("scratch", "lpa@180 transfer.source_data=uniform"):
        write_condition(tmp_path, "custom", label, scratch_rate, seeds=range(2))
    frame, _ = report.prepare(load_all([tmp_path]))
    figure = plot.custom_figure(frame, "custom", "two_link")
    ax = figure.axes[0]
    assert ax.get_legend().get_bbox_to_anchor().transformed(ax.transAxes.inverted()).x0 > 1.0
    assert figure.get_figwidth() > 7.0


def test_verdicts_from_fewer_seeds_than_the_papers_say_so(tmp_path):
    """One seed per condition gave 'reproduced' with nothing but '(n=1)' deep in a cell."""
    write_fig3(tmp_path / "ten")
    assert "read verdicts from so few runs" not in report.build_report(load_all([tmp_path / "ten"]))
    for experiment in ("fig3a", "fig3b"):
        for label in ("scratch", "pa@60" if experiment == "fig3a" else "lpa@180"):
            write_condition(tmp_path / "few", experiment, label, scratch_rate, seeds=range(2 if label == "scratch" else 1),
                            transfer="none" if label == "scratch" else label[:label.index("@")],
                            transfer_at=None if label == "scratch" else float(label.split("@")[1]))
    text = report.build_report(load_all([tmp_path / "few"]))
    assert ("Seeds per condition behind these verdicts: fig3a 1-2, fig3b 1-2, where the paper averages "
            "10; read verdicts from so few runs as indicative.") in text


def test_the_seed_caution_counts_the_pairs_the_verdicts_use(tmp_path):
    """Paired with scratch, lpa@900 on seeds 8-17 against scratch on 0-9 is n=2 (no caution was
    given); a one-seed label the claims never read gave a false one."""
    times = [float(t) for t in range(0, 5000, 600)] + [5000.0]

    def flat(t, seed):
        return 0.5
    common = dict(robot="three_link", times=times)
    write_condition(tmp_path / "a", "fig4", "scratch", flat, **common)
    write_condition(tmp_path / "a", "fig4", "lpa@900", flat, transfer="lpa", transfer_at=900.0,
                    accuracy=0.93, reuse=1.0, **common)
    write_condition(tmp_path / "a", "fig4", "lpa@600", flat, transfer="lpa", transfer_at=600.0,
                    seeds=range(1), **common)
    assert "read verdicts from so few" not in report.build_report(load_all([tmp_path / "a"]))
    write_condition(tmp_path / "b", "fig4", "scratch", flat, **common)
    write_condition(tmp_path / "b", "fig4", "lpa@900", flat, transfer="lpa", transfer_at=900.0,
                    accuracy=0.93, reuse=1.0, seeds=range(8, 18), **common)
    assert "behind these verdicts: fig4 2-10, where" in report.build_report(load_all([tmp_path / "b"]))


def test_variants_are_found_beside_paper_runs_that_recorded_no_settings(tmp_path):
    """Older paper runs without recorded settings made the whole group unreadable: k=5 runs were
    pooled with them, silently (claim b: +0.075, n=20, instead of +0.200, n=10)."""
    from kt.config import preset_settings

    write_fig3(tmp_path / "paper")  # no settings recorded
    alone = claims(load_all([tmp_path / "paper"]))
    write_condition(tmp_path / "k5", "fig3b", "scratch", scratch_rate, seeds=range(10, 20))
    write_condition(tmp_path / "k5", "fig3b", "lpa@180", transfer_rate(180, -0.05, -0.05), transfer="lpa",
                    transfer_at=180.0, accuracy=0.97, reuse=1.0, seeds=range(10, 20))
    for results in (tmp_path / "k5").rglob("results.csv"):
        rows = load_all([results])
        science = {**preset_settings("fig3b")[rows["label"].iloc[0]], "explorer.k": 5}
        write_results(results.parent, rows.drop(columns=["source_file", "settings"]).to_dict("records"),
                      config_hash="test", meta={"settings": science})
    frame, notes = report.prepare(load_all([tmp_path]))
    assert {"lpa@180 explorer.k=5", "scratch explorer.k=5"} <= set(frame["label"])
    assert claims(load_all([tmp_path]))["b"].measured == alone["b"].measured
    # A prepared frame beside unprepared rows (no variant flag yet): the latter are no variants.
    raw = load_all([tmp_path / "paper"])
    mixed = pd.concat([frame[frame["experiment"] == "fig3a"], raw[raw["experiment"] == "fig3b"]])
    assert len(report.claim_rows(report.prepare(mixed)[0])) == len(mixed)


def test_save_figure_takes_a_folder_as_a_str(tmp_path):
    """``save_figure(fig, "figures", "x")`` from a notebook failed on ``str / str``."""
    import matplotlib.pyplot as plt

    figure = plt.figure()
    try:
        paths = plot.save_figure(figure, str(tmp_path), "x")
    finally:
        plt.close(figure)
    assert [p.name for p in paths] == [f"x.{fmt}" for fmt in plot.FORMATS] and all(p.stat().st_size for p in paths)


def test_the_transfer_runs_source_data_is_named_in_figures_and_report(tmp_path):
    """negative_transfer's lpa@900 (uniform source data) and fig4's (around the correspondences)
    carry one label: the report and the figure titles said nothing of the difference."""
    for name, source_data in (("uniform", "uniform"), ("around", "correspondence")):
        rows = rows_for(name, "lpa@180", 0, transfer_rate(180, 0.2, 0.1), transfer="lpa", transfer_at=180.0,
                        accuracy=0.9, reuse=1.0)
        write_results(tmp_path / name / "lpa", rows, meta={"settings": {"transfer.source_data": source_data}})
        write_results(tmp_path / name / "scratch", rows_for(name, "scratch", 0, scratch_rate),
                      meta={"settings": {"transfer.source_data": "uniform"}})  # no transfer: not read
    frame, _ = report.prepare(load_all([tmp_path]))
    assert report.source_data_text(frame, "uniform") == "source data: uniform (uniform over the source's joint range)"
    assert report.source_data_text(frame, "around") == ("source data: correspondence (around the target's "
                                                        "explored commands)")
    text = report.build_report(load_all([tmp_path]))
    assert "The transfer runs' source data: correspondence (around the target's explored commands)." in text
    figure = plot.learning_curves(frame, "uniform", "title")  # a Figure of its own, not pyplot's
    assert figure.axes[0].get_title() == "title\nsource data: uniform (uniform over the source's joint range)"


def test_a_key_only_some_runs_record_still_keeps_its_values_apart(tmp_path):
    """Box-goal runs record no explorer.goal_cell (it does nothing there): workspace runs with two
    cells beside them were drawn as one curve, the rows of the file whose path sorts last."""
    cases = (("box", {"explorer.goal_region": "box"}),
             ("fine", {"explorer.goal_region": "workspace", "explorer.goal_cell": 0.01}),
             ("coarse", {"explorer.goal_region": "workspace", "explorer.goal_cell": 0.2}))
    for i, (name, settings) in enumerate(cases):
        rows = rows_for("custom", "scratch", 0, lambda t, seed, i=i: scratch_rate(t, seed) * (1 - 0.1 * i))
        write_results(tmp_path / name, rows, meta={"settings": settings})
    frame, notes = report.prepare(load_all([tmp_path]))
    assert sorted(frame["label"].unique()) == [
        "scratch explorer.goal_cell=0.01 explorer.goal_region=workspace",
        "scratch explorer.goal_cell=0.2 explorer.goal_region=workspace",
        "scratch explorer.goal_region=box"]
    assert not [n for n in notes if "more than one results file" in n]


def test_a_figure_of_many_long_named_curves_keeps_its_axes_and_colours(tmp_path):
    """24 variants named like 'lpa@180 explorer.k=10 explorer.noise=0.2': the axes collapsed
    under the legend (matplotlib: 'constrained_layout not applied') and tab10's colours repeated."""
    for i in range(24):
        label = f"lpa@180 explorer.k={i} explorer.noise={i / 100:g} explorer.weights=uniform"
        write_results(tmp_path / str(i), rows_for("custom", label, 0, scratch_rate))
    frame, _ = report.prepare(load_all([tmp_path]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the collapse is a UserWarning at draw time
        figure = plot.learning_curves(frame, "custom", "many")
        plot.save_figure(figure, tmp_path / "out", "many")
    lines = [line for line in figure.axes[0].get_lines() if not line.get_label().startswith("_")]
    assert len({(line.get_color(), line.get_linestyle()) for line in lines}) == 24
    # tab10 with a line style per round, not tab20's light and dark pairs of one hue (a probe)
    from matplotlib import colormaps
    assert {tuple(line.get_color()) for line in lines} <= set(colormaps["tab10"].colors)
    assert figure.axes[0].get_position().width > 0.2  # of the figure: the axes did not collapse


def test_results_are_found_through_symlinked_folders_once(fig3_runs, tmp_path):
    """A folder of links to the sweeps one compares read as 'no results.csv found'."""
    from kt.results import find_results

    (tmp_path / "links").mkdir()
    (tmp_path / "links" / "fig3").symlink_to(fig3_runs, target_is_directory=True)
    (tmp_path / "links" / "again").symlink_to(fig3_runs, target_is_directory=True)  # read once
    (tmp_path / "links" / "loop").symlink_to(tmp_path / "links", target_is_directory=True)
    assert len(find_results([tmp_path / "links"])) == len(find_results([fig3_runs])) > 0
    # The same folder spelt three ways is read once (kt-plot counted each spelling).
    spelt = [fig3_runs, f"{fig3_runs}/", fig3_runs / ".." / fig3_runs.name]
    assert len(find_results(spelt)) == len(find_results([fig3_runs]))


def test_the_best_threshold_claim_says_how_far_0005_m_is_from_the_best(tmp_path):
    """Claim l named the best threshold alone: a winner 0.003 ahead read like a clear one."""
    times = [float(t) for t in range(0, 5000, 60)] + [5000.0]
    common = dict(robot="three_link", times=times, seeds=range(4), transfer="lpa", transfer_at=900.0,
                  accuracy=1.0)

    def rate(extra):
        return lambda t, seed: 0.1 + 0.5 * t / 5000.0 + 0.005 * seed + (extra if t >= 900 else 0.0)

    write_condition(tmp_path, "fig5", "scratch", rate(0.0), robot="three_link", times=times, seeds=range(4))
    for threshold, extra in ((0.005, 0.2), (0.01, 0.25)):
        write_condition(tmp_path, "fig5", f"lpa@900 thr={threshold:g}", rate(extra), threshold=threshold,
                        reuse=report.PAPER_REUSE[threshold], **common)
    checked = claims(load_all([tmp_path]))
    assert checked["l"].verdict == report.NOT_REPRODUCED
    assert "at 960 s: 0.01 m (0.454; 0.005 m -0.050 ± 0.000 s.e. (n=4))" in checked["l"].measured, checked["l"]


def test_a_threshold_within_two_paired_se_of_the_best_is_tied_with_it(tmp_path):
    """Claim l named the best by its mean alone: 0.02 m 'best' after 60 % of the time, when it
    was 0.0003 ± 0.0013 from 0.01 m. A difference within 2 paired s.e. is now a tie, said so."""
    times = [float(t) for t in range(0, 5000, 60)] + [5000.0]
    common = dict(robot="three_link", times=times, seeds=range(4), transfer="lpa", transfer_at=900.0,
                  accuracy=1.0)

    def rate(extra, wobble=0.0):
        return lambda t, seed: (0.1 + 0.5 * t / 5000.0 + 0.005 * seed
                                + (extra + wobble * (1 if seed % 2 else -1) if t >= 900 else 0.0))

    write_condition(tmp_path, "fig5", "scratch", rate(0.0), robot="three_link", times=times, seeds=range(4))
    write_condition(tmp_path, "fig5", "lpa@900 thr=0.005", rate(0.2495, 0.002), threshold=0.005,
                    reuse=report.PAPER_REUSE[0.005], **common)
    write_condition(tmp_path, "fig5", "lpa@900 thr=0.01", rate(0.25), threshold=0.01,
                    reuse=report.PAPER_REUSE[0.01], **common)
    checked = claims(load_all([tmp_path]))
    assert "at 960 s: 0.01 m (0.454; tied with 0.005 m; 0.005 m -0.001 ± 0.001 s.e. (n=4))" in \
        checked["l"].measured, checked["l"]
    assert checked["l"].verdict == report.REPRODUCED
    # Further apart than 2 s.e. (0.002 ± 0.0008, 2.5 s.e.): no tie, and 0.005 m is not the best.
    write_condition(tmp_path, "fig5", "lpa@900 thr=0.005", rate(0.248, 0.0014), threshold=0.005,
                    reuse=report.PAPER_REUSE[0.005], **common)
    checked = claims(load_all([tmp_path]))
    assert "tied" not in checked["l"].measured and checked["l"].verdict == report.NOT_REPRODUCED


def test_runs_of_a_model_of_ones_own_are_kept_apart_from_kts_model(tmp_path):
    """A run with kt's nearest-neighbour model records no explorer.model_class (its results.json
    is as before the key existed), so beside runs that record one the key was compared among the
    latter alone and both models' curves became one. The missing key now reads as null."""
    from kt.config import preset_settings

    def record(root, change, drop=()):
        for results in root.rglob("results.csv"):
            rows = load_all([results])
            label = rows["label"].iloc[0]
            science = {**preset_settings(rows["experiment"].iloc[0])[label], **change}
            for key in drop:
                science.pop(key)
            write_results(results.parent, rows.drop(columns=["source_file", "settings"]).to_dict("records"),
                          config_hash="test", meta={"settings": science})

    write_fig3(tmp_path / "paper")
    record(tmp_path / "paper", {})
    write_fig3(tmp_path / "mine", lpa_lift_180=0.01)
    mine = {"explorer.model_class": "mymodels.Affine", "explorer.model_batch": 1}
    record(tmp_path / "mine", mine, drop=("explorer.k", "explorer.weights"))
    frame, notes = report.prepare(load_all([tmp_path]))
    assert {"lpa@180", "lpa@180 explorer.model_class=mymodels.Affine", "scratch",
            "scratch explorer.model_class=mymodels.Affine"} <= set(frame["label"])
    # A key the preset has no value for (model_batch) was never compared beside a preset: the
    # two batch sizes were one curve holding one file's rows.
    write_fig3(tmp_path / "batched", lpa_lift_180=0.02)
    record(tmp_path / "batched", {**mine, "explorer.model_batch": 64}, drop=("explorer.k", "explorer.weights"))
    frame, notes = report.prepare(load_all([tmp_path]))
    assert {"lpa@180", "lpa@180 explorer.model_batch=1 explorer.model_class=mymodels.Affine",
            "lpa@180 explorer.model_batch=64 explorer.model_class=mymodels.Affine"} <= set(frame["label"])
    shutil.rmtree(tmp_path / "batched")
    paper = claims(load_all([tmp_path / "paper"]))
    assert {k: c.measured for k, c in claims(load_all([tmp_path])).items()} == \
        {k: c.measured for k, c in paper.items()}
    # Outside a preset: one custom experiment holding both models' runs.
    for label, model in (("scratch", None), ("scratch", "mymodels.Affine")):
        root = tmp_path / "custom" / str(model)
        write_condition(root, "custom", label, scratch_rate, seeds=range(2))
        for results in root.rglob("results.csv"):
            rows = load_all([results])
            science = {"explorer.k": 3} if model is None else {"explorer.model_class": model}
            write_results(results.parent, rows.drop(columns=["source_file", "settings"]).to_dict("records"),
                          config_hash="test", meta={"settings": science})
    frame, notes = report.prepare(load_all([tmp_path / "custom"]))
    assert set(frame["label"]) == {"scratch explorer.model_class=null", "scratch explorer.model_class=mymodels.Affine"}


def test_files_and_folders_this_user_cannot_read_are_named_and_skipped(tmp_path, monkeypatch):
    """An unreadable results.csv ended kt-plot in a PermissionError traceback, and an unreadable
    folder was passed over in silence (os.walk drops the error). Tests run as root, who reads
    everything: the two calls are made to fail as for another user."""
    import os
    from pathlib import Path

    for name in ("a", "b", "c"):
        write_condition(tmp_path / name, "custom", "scratch", scratch_rate, seeds=range(1))
    locked_file = next((tmp_path / "b").rglob("results.csv"))
    locked_folder = tmp_path / "c"
    read_bytes, scandir = Path.read_bytes, os.scandir

    def no_read(self):
        if self == locked_file:
            raise PermissionError(13, "Permission denied", str(self))
        return read_bytes(self)

    def no_list(path="."):
        if Path(path) == locked_folder:
            raise PermissionError(13, "Permission denied", str(path))
        return scandir(path)

    monkeypatch.setattr(Path, "read_bytes", no_read)
    monkeypatch.setattr(os, "scandir", no_list)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frame = load_all([tmp_path])
    said = [str(w.message) for w in caught]
    assert len(frame["source_file"].unique()) == 1
    assert f"skipping {locked_file}: cannot be read (Permission denied)" in said, said
    assert f"skipping {locked_folder}: cannot read the folder (Permission denied)" in said, said


def test_a_dollar_in_a_label_is_text_not_mathtext(tmp_path):
    """A label such as '$x^$' failed its figure with matplotlib's mathtext parse error."""
    write_condition(tmp_path / "runs", "custom", "$x^$", scratch_rate, seeds=range(2))
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        assert plot.main([str(tmp_path / "runs"), "--out", str(tmp_path / "out")]) == 0
    assert "could not draw" not in err.getvalue(), err.getvalue()
    assert (tmp_path / "out" / "figures" / "custom_two_link.png").is_file()


def test_robot_names_that_read_alike_as_file_names_get_figures_of_their_own(tmp_path):
    """'arm/v2' and 'arm v2' both became custom_arm_v2: kt-plot said 8 figure files and wrote
    4, one robot's over the other's."""
    for robot in ("arm/v2", "arm v2"):
        write_condition(tmp_path / "runs" / robot.replace("/", "-").replace(" ", "+"), "custom",
                        "scratch", scratch_rate, seeds=range(2), robot=robot)
    out = io.StringIO()
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(out):
        assert plot.main([str(tmp_path / "runs"), "--out", str(tmp_path / "out")]) == 0
    pngs = sorted(p.name for p in (tmp_path / "out" / "figures").glob("custom_*.png"))
    assert len(pngs) == 2 and all(p.startswith("custom_arm_v2_") for p in pngs), pngs
    # A name that needed no change keeps it beside one that reads alike (a review).
    write_condition(tmp_path / "clean", "custom", "scratch", scratch_rate, seeds=range(2), robot="arm_v2")
    write_condition(tmp_path / "clean" / "b", "custom", "scratch", scratch_rate, seeds=range(2), robot="arm v2")
    stems = [stem for stem, _ in plot.figure_jobs(report.prepare(load_all([tmp_path / "clean"]))[0])]
    assert "custom_arm_v2" in stems and len([s for s in stems if s.startswith("custom_arm_v2_")]) == 1, stems


def test_curves_are_the_mean_and_their_band_one_sd_with_a_skewed_seed(tmp_path):
    """The planted seeds lay symmetric around their mean, so a median curve or a 2-s.d. band
    passed (a mutation audit): one seed far above the others tells them apart."""
    def rate(t, seed):
        return 0.7 if seed == 2 else 0.1

    write_condition(tmp_path, "custom", "scratch", rate, seeds=range(3))
    frame, _ = report.prepare(load_all([tmp_path]))
    stats = report.curve_stats(frame, "custom", "two_link")
    assert np.allclose(stats["mean"], 0.3) and np.allclose(stats["std"], np.std([0.1, 0.1, 0.7], ddof=1))
    figure = plot.custom_figure(frame, "custom", "two_link")
    ax = figure.axes[0]
    line = ax.get_lines()[0]
    assert np.allclose(line.get_ydata(), 0.3)
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    sd = np.std([0.1, 0.1, 0.7], ddof=1)
    assert np.isclose(band.min(), 0.3 - sd) and np.isclose(band.max(), 0.3 + sd)


def test_a_file_where_the_figures_folder_goes_is_refused_up_front(tmp_path):
    """--out DIR whose figures/ is a file printed one error per figure, then wrote the report."""
    write_condition(tmp_path / "runs", "custom", "scratch", scratch_rate, seeds=range(2))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "figures").write_text("not a folder")
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(err):
        assert plot.main([str(tmp_path / "runs"), "--out", str(tmp_path / "out")]) == 2
    assert err.getvalue().strip().splitlines() == [
        f"kt-plot: error: refusing --out {tmp_path / 'out'}: {tmp_path / 'out' / 'figures'} is a file, "
        "not the folder for the figures"]
    assert not (tmp_path / "out" / "report.md").exists()


def test_a_class_run_without_a_parameter_is_apart_from_one_with_it(tmp_path):
    """model_params {} records no key, so beside {ridge: 10} the key was compared among the one
    file that had it and both runs were one curve (a diff review). The run without it ran the
    class's default, which its label says (it read ridge=null, as if set to None)."""
    for name, params in (("plain", {}), ("ridged", {"explorer.model_params.ridge": 10.0}),
                         ("none", {"explorer.model_params.ridge": None})):
        write_condition(tmp_path / name, "custom", "scratch", scratch_rate, seeds=range(2))
        for results in (tmp_path / name).rglob("results.csv"):
            rows = load_all([results])
            write_results(results.parent, rows.drop(columns=["source_file", "settings"]).to_dict("records"),
                          config_hash="test", meta={"settings": {"explorer.model_class": "m.A", **params}})
    frame, _ = report.prepare(load_all([tmp_path]))
    assert set(frame["label"]) == {"scratch explorer.model_params.ridge=default",
                                   "scratch explorer.model_params.ridge=10",
                                   "scratch explorer.model_params.ridge=null"}
    # Another class without the parameter is not given it (a review): it differs by its class.
    write_condition(tmp_path / "other", "custom", "scratch", scratch_rate, seeds=range(2))
    for results in (tmp_path / "other").rglob("results.csv"):
        rows = load_all([results])
        write_results(results.parent, rows.drop(columns=["source_file", "settings"]).to_dict("records"),
                      config_hash="test", meta={"settings": {"explorer.model_class": "m.B"}})
    frame, _ = report.prepare(load_all([tmp_path]))
    assert "scratch explorer.model_class=m.B" in set(frame["label"]), set(frame["label"])


def test_hand_made_files_may_write_nan_in_number_columns_and_plain_names_keep_their_stem(tmp_path):
    """Reading labels such as NA as text must not refuse 'nan' in a number column, as pandas
    reads it; and only names that collide as file names get a hash in their figure's name."""
    write_condition(tmp_path / "runs", "custom", "scratch", scratch_rate, seeds=range(2), robot="arm@2")
    path = next((tmp_path / "runs").rglob("results.csv"))
    text = path.read_text().splitlines()
    header = text[0].split(",")
    column = header.index("transfer_at")
    rows = [line.split(",") for line in text[1:]]
    for row in rows:
        row[column] = "nan"
    (tmp_path / "hand").mkdir()
    (tmp_path / "hand" / "results.csv").write_text("\n".join([text[0]] + [",".join(r) for r in rows]) + "\n")
    frame = load_all([tmp_path / "hand"])
    assert frame["transfer_at"].isna().all() and len(frame) == len(rows)
    stems = [stem for stem, _ in plot.figure_jobs(report.prepare(load_all([tmp_path / "runs"]))[0])]
    assert "custom_arm_2" in stems and "task_spaces_arm_2" in stems


def write_fig5(root, lifts):
    """fig5 runs: scratch, and per label a lift from the transfer at 900 s on (+0.002 on odd seeds)."""
    times = [float(t) for t in range(0, 5000, 300)] + [5000.0]

    def base(t, seed):
        return 0.05 + 0.4 * t / 5000.0 + 0.01 * (seed - 4.5)

    write_condition(root, "fig5", "scratch", base, robot="three_link", times=times)
    for label, lift in lifts.items():
        threshold = float(label.split("=")[1]) if "=" in label else None
        write_condition(root, "fig5", label,
                        lambda t, seed, lift=lift: base(t, seed) + (lift + 0.002 * (seed % 2)) * (t >= 900),
                        robot="three_link", times=times, transfer="lpa", transfer_at=900.0,
                        threshold=threshold, accuracy=0.9, reuse=0.8)


@pytest.mark.parametrize("tiny, verdict", [(0.14, True), (0.2, False)])
def test_claim_o_reads_a_small_improvement_as_at_most_half_each_larger_threshold_s_lift(tmp_path, tiny, verdict):
    """Claim o asked only that 0.001 m lift less than the others, so a lift of 0.29 beside 0.3
    was "only a small improvement" (a review); it is now at most half of each one's lift."""
    write_fig5(tmp_path, {"lpa@900 thr=0.001": tiny, "lpa@900 thr=0.005": 0.30, "lpa@900 thr=0.02": 0.32})
    claim = claims(load_all([tmp_path]))["o"]
    assert claim.verdict == ("reproduced" if verdict else "not reproduced"), claim.measured
    assert f"vs 0.005 m: -{0.301 - tiny - 0.001:.3f}" in claim.measured
    assert f"({(tiny + 0.001) / 0.301:.0%} of its lift)" in claim.measured
    # A larger threshold that does not lift leaves no ratio (a division by zero stopped kt-plot).
    write_fig5(tmp_path / "flat", {"lpa@900 thr=0.001": tiny, "lpa@900 thr=0.005": 0.30, "lpa@900 thr=0.02": -0.05})
    claim = claims(load_all([tmp_path / "flat"]))["o"]
    assert claim.verdict == "not reproduced" and "vs 0.02 m: " in claim.measured
    assert "(its lift is not positive)" in claim.measured


def test_fig5_panels_below_show_each_threshold_less_0_005_m_paired_by_seed(tmp_path):
    """Fig. 5's claims rest on differences of 0.01-0.03 that its ± 1 s.d. bands and bars hide (a
    review): a panel below each gives the paired difference to 0.005 m, with its s.e."""
    write_fig5(tmp_path, {"lpa@900 thr=0.005": 0.30, "lpa@900 thr=0.02": 0.32, "lpa@900": 0.31})
    frame = report.paper_rows(report.prepare(load_all([tmp_path]))[0])
    top, below = plot.fig5a(frame).axes[:2]
    assert below.get_ylabel().startswith("less lpa@900 thr=0.005")
    curves = {round(float(line.get_ydata()[-1]), 6) for line in below.get_lines()[:-1]}  # last: y=0
    assert curves == {0.02, 0.01}  # 0.02 m and unfiltered; scratch and 0.005 m itself are not drawn
    bars = plot.fig5b(frame).axes[1]
    ends = sorted(round(float(y), 6) for line in bars.get_lines() for y in line.get_ydata()
                  if line.get_marker() in ("o", "s"))
    assert ends == sorted([0.0, 0.02, 0.01] * 5)  # at each of the five fractions
    title = plot.EXPERIMENT_FIGURES["fig4_uniform"][0]
    assert title[0] == "fig4_uniform_three_link"  # the README's file name, now titled as Fig. 4b


def test_a_run_without_recorded_settings_beside_runs_with_them_is_noted(tmp_path):
    """A results.csv copied without its results.json switched off the separation of its label
    silently: it was averaged with the others whatever its configuration (a probe)."""
    for seed in (0, 1):
        write_results(tmp_path / str(seed), rows_for("custom", "lpa@120", seed, scratch_rate),
                      meta={"settings": {"explorer.noise": 0.05}})
    write_results(tmp_path / "2", rows_for("custom", "lpa@120", 2, scratch_rate), meta={"settings": {"explorer.noise": 0.1}})
    (tmp_path / "2" / "results.json").unlink()
    frame, notes = report.prepare(load_all([tmp_path]))
    assert set(frame["label"]) == {"lpa@120"}
    assert notes == ["custom / lpa@120: 1 of 3 runs recorded no settings (no results.json), so kt-plot "
                     "cannot tell whether they share the others' configuration; they are one curve with them"]


def test_labels_that_differ_in_a_key_no_label_names_are_noted(tmp_path):
    """scratch explored with explorer.noise=0.1 beside lpa@120 with 0.05: one figure, plain labels,
    no word (a probe); a variant whose label names its key is no such case."""
    for label, noise in (("scratch", 0.1), ("lpa@120", 0.05), ("lpa@120 explorer.noise=0.2", 0.2)):
        write_results(tmp_path / label.replace(" ", "_"), rows_for("custom", label, 0, scratch_rate),
                      meta={"settings": {"explorer.noise": noise, "transfer.method": "lpa"}})
    _, notes = report.prepare(load_all([tmp_path]))
    assert notes == ["custom / two_link: its labels differ in explorer.noise (lpa@120: 0.05; scratch: 0.1), "
                     "which no label names: its figure and table set them side by side as if only the "
                     "transfer differed"]
