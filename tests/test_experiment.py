"""kt.experiment.run end to end on tiny schedules: the rows' schedule, determinism, no state
leaking between runs, and transfers that keep nothing or learn from degenerate data."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
from strategies import transfer_during_motor_babbling

from kt.experiment import run
from kt.results import COLUMNS, NUMERIC_COLUMNS, write_results

SMALL = ("schedule.duration=60", "schedule.eval_every=30", "schedule.transfer_at=30")
SCRATCH = ("schedule.duration=60", "schedule.eval_every=30", "transfer=none")  # a transfer time: warned of


def quiet_run(settings):
    """``run`` without the RuntimeWarnings small LPA clusters give (degenerate covariances)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return run(settings)


def csv_bytes(tmp_path, rows, name):
    return write_results(tmp_path / name, rows, config_hash="test").read_bytes()


def assert_no_nan(rows):
    for row in rows:
        for column in NUMERIC_COLUMNS:
            value = row[column]
            assert value is None or math.isfinite(value), f"{column}={value!r} in {row}"


@pytest.fixture(scope="module")
def lpa_rows(settings_for):
    return quiet_run(settings_for(*SMALL))


# ----------------------------------------------------------------------------- the schedule
def test_rows_follow_the_interface_schedule(lpa_rows):
    assert [r["time"] for r in lpa_rows] == [0.0, 30.0, 60.0]
    assert all(set(COLUMNS) <= set(r) for r in lpa_rows)
    assert [r["n_own"] for r in lpa_rows] == [0, 30, 60]
    first, at_transfer, last = lpa_rows
    assert first["label"] == "lpa@30" and first["transfer_at"] == 30.0 and first["robot"] == "two_link"
    assert first["transfer_accuracy"] is None and first["reuse_fraction"] is None
    assert first["n_transferred"] == 0
    # an evaluation at the transfer time sees the model after the transfer
    assert at_transfer["n_transferred"] > 0 and 0.0 <= at_transfer["transfer_accuracy"] <= 1.0
    assert at_transfer["reuse_fraction"] == 1.0 and last["n_transferred"] == at_transfer["n_transferred"]
    assert_no_nan(lpa_rows)


def test_scratch_rows_have_no_transfer_columns(settings_for):
    rows = run(settings_for(*SCRATCH))
    assert all(r["label"] == "scratch" and r["transfer"] == "none" for r in rows)
    assert all(r["transfer_at"] is None and r["threshold"] is None for r in rows)
    assert all(r["n_transferred"] == 0 and r["transfer_accuracy"] is None for r in rows)


def test_a_transfer_between_evaluations_happens_at_its_own_time(settings_for):
    rows = quiet_run(settings_for("schedule.duration=90", "schedule.eval_every=30",
                                  "schedule.transfer_at=55"))
    assert [r["n_transferred"] > 0 for r in rows] == [False, False, True, True]
    assert [r["n_own"] for r in rows] == [0, 30, 60, 90]
    # No evaluation at 55 s, so no row holds the model just before the transfer.
    assert all(r["reaching_rate_before_transfer"] is None for r in rows)


def test_the_transfer_row_holds_the_evaluation_just_before_it_which_is_the_scratch_twins(settings_for):
    """The curve's step at the transfer: the same evaluation of the model before it. Before the
    transfer a run explores exactly as its scratch twin, so the two must agree to the bit."""
    common = ("schedule.duration=90", "schedule.eval_every=30", "seed=4")
    rows = quiet_run(settings_for(*common, "schedule.transfer_at=60"))
    twin = quiet_run(settings_for(*common, "transfer=none"))
    before = [(r["reaching_rate_before_transfer"], r["mean_error_before_transfer"]) for r in rows]
    assert before[:2] == [(None, None)] * 2 and before[3] == (None, None)
    assert before[2] == (twin[2]["reaching_rate"], twin[2]["mean_error"])
    assert rows[2]["n_transferred"] > 0 and rows[2]["mean_error"] != twin[2]["mean_error"]
    assert all(r["reaching_rate_before_transfer"] is None for r in twin)


def test_a_transfer_at_the_last_evaluation(settings_for):
    rows = quiet_run(settings_for("schedule.duration=60", "schedule.eval_every=30",
                                  "schedule.transfer_at=60"))
    assert [r["n_transferred"] > 0 for r in rows] == [False, False, True]


def test_the_scratch_twin_explores_identically_before_the_transfer(settings_for):
    schedule = ("schedule.duration=90", "schedule.eval_every=30", "schedule.transfer_at=60")
    scratch = run(settings_for(*schedule, "transfer=none"))
    lpa = quiet_run(settings_for(*schedule))
    for a, b in zip(scratch[:2], lpa[:2]):
        assert (a["reaching_rate"], a["mean_error"]) == (b["reaching_rate"], b["mean_error"])


# ----------------------------------------------------------------------------- thresholds
def test_a_threshold_that_keeps_no_point_completes_like_scratch(settings_for):
    """transfer.threshold=1e-9: n_transferred 0 and reuse_fraction 0, and the curve is scratch's."""
    rows = quiet_run(settings_for(*SMALL, "transfer.threshold=1e-9"))
    assert [r["n_transferred"] for r in rows] == [0, 0, 0]
    assert [r["reuse_fraction"] for r in rows] == [None, 0.0, 0.0]
    assert rows[1]["transfer_accuracy"] is not None  # measured before the filter
    assert rows[1]["label"] == "lpa@30 thr=1e-09" and rows[1]["threshold"] == 1e-9
    assert_no_nan(rows)
    scratch = run(settings_for(*SCRATCH))
    assert [r["reaching_rate"] for r in rows] == [r["reaching_rate"] for r in scratch]


def test_a_loose_threshold_keeps_what_it_should(settings_for, lpa_rows):
    rows = quiet_run(settings_for(*SMALL, "transfer.threshold=0.01"))
    assert 0.0 < rows[1]["reuse_fraction"] <= 1.0
    assert rows[1]["n_transferred"] <= lpa_rows[1]["n_transferred"]
    assert rows[1]["reuse_fraction"] == pytest.approx(rows[1]["n_transferred"] / 60)


# ----------------------------------------------------------------------------- degenerate data
@pytest.mark.parametrize("overrides", [
    ("transfer=pa",),
    ("transfer.source_data=uniform",),
    ("transfer.source_data=babbling",),
    ("explorer.noise=0",),                       # noiseless babbling: many repeated commands
    ("explorer.noise=0", "transfer=pa"),
    ("explorer.k=1", "explorer.goal_region=workspace"),
    ("transfer.max_components=1",),
], ids=lambda o: " ".join(o))
def test_runs_never_produce_nan(settings_for, overrides):
    assert_no_nan(quiet_run(settings_for(*SMALL, *overrides)))


def test_a_transfer_from_the_fewest_correspondences_allowed(settings_for):
    """Two-link: D = 4, so 7 correspondences (2d + 3) is the least the config allows."""
    for method in ("pa", "lpa"):
        rows = quiet_run(settings_for("schedule.duration=14", "schedule.eval_every=7",
                                      "schedule.transfer_at=7", f"transfer={method}"))
        assert rows[1]["n_own"] == 7 and rows[1]["n_transferred"] > 0
        assert_no_nan(rows)


def test_an_evaluation_at_a_fractional_transfer_time_sees_the_transfer(settings_for):
    """INTERFACE.md: an evaluation at the transfer time sees the model after the transfer, also
    when the time is a multiple that floating point does not hit exactly (3 x 0.7 s)."""
    rows = quiet_run(settings_for("explorer.rate=10", "schedule.duration=4.9", "schedule.eval_every=0.7",
                                  "schedule.transfer_at=2.1", "transfer=pa"))
    assert [row["time"] for row in rows] == [0.0, 0.7, 1.4, 2.1, 2.8, 3.5, 4.2, 4.9]
    assert rows[2]["n_transferred"] == 0 and rows[3]["n_transferred"] > 0 and rows[3]["n_own"] == 21


def test_a_fractional_rate_collects_one_sample_every_one_over_rate_seconds(settings_for):
    """n_own at t is floor(t x rate): Python's round (half to even) gave 2, 3, 4, 6, 8, 9, 10
    at 1-7 s for 1.5 samples per second."""
    rows = quiet_run(settings_for("explorer.rate=1.5", "schedule.duration=7", "schedule.eval_every=1",
                                  "transfer=none"))
    assert [row["n_own"] for row in rows] == [0, 1, 3, 4, 6, 7, 9, 10]


def test_three_link_robots_run(settings_for):
    rows = quiet_run(settings_for("robot=three_link", "schedule=three_link", *SMALL))
    assert rows[-1]["robot"] == "three_link" and rows[-1]["n_transferred"] > 0
    assert_no_nan(rows)


def test_a_five_link_arm_runs(settings_for):
    """Five joints: the goal region's grid of 64 values per joint would be 2^30 positions (a
    MemoryError for 8 GiB, then 40 GB); kt's grids stay within kt.robots.GRID_POINTS."""
    arm = [f"robot.{side}.{key}={value}" for side in ("source", "target") for key, value in (
        ("lengths", "[0.3,0.3,0.2,0.1,0.1]"),
        ("joint_limits", "[[-1.57,1.57],[0,1.57],[-1.57,1.57],[-1.57,1.57],[-1.57,1.57]]"))]
    rows = quiet_run(settings_for(*SMALL, "transfer=pa", "robot.name=five_link", *arm))
    assert rows[-1]["robot"] == "five_link"
    assert rows[-1]["n_transferred"] > 0 and rows[-1]["reaching_rate"] > 0
    assert_no_nan(rows)


def test_arms_of_ones_own_under_a_packaged_robots_name_are_named_in_a_warning(settings_for, caplog):
    """kt-plot pools runs by (experiment, robot, label): other arms must not pass as two_link."""
    with caplog.at_level("WARNING", logger="kt"):
        run(settings_for(*SCRATCH, "robot=three_link", "schedule=three_link"))
        run(settings_for(*SCRATCH, "robot.name=my_arm", "robot.target.lengths=[0.6,0.4]"))
        assert not caplog.records
        run(settings_for(*SCRATCH, "robot.target.lengths=[0.6,0.4]"))
        run(settings_for(*SCRATCH, "robot.source.joint_limits=[[-1,0],[0.4,2.9]]",
                         "robot.target.joint_limits=[[-1,0],[0.4,2.9]]"))
    said = [r.getMessage() for r in caplog.records]
    plot = ("(beside that pair's runs kt-plot names their curves by the lengths or limits that "
            "differ, and it draws the task spaces of conf/robot/two_link.yaml); set robot.name to a "
            "name of your own")
    assert said == [
        "robot.name=two_link but robot.target differs from conf/robot/two_link.yaml: results.csv "
        "will call these arms two_link " + plot,
        "robot.name=two_link but robot.source and robot.target differ from conf/robot/two_link.yaml: "
        "results.csv will call these arms two_link " + plot]


# ----------------------------------------------------------------------------- determinism
def test_the_same_seed_gives_identical_bytes(tmp_path, settings_for, lpa_rows):
    again = quiet_run(settings_for(*SMALL))
    assert again == lpa_rows
    assert csv_bytes(tmp_path, again, "a") == csv_bytes(tmp_path, lpa_rows, "b")


def test_different_seeds_differ(settings_for, lpa_rows):
    other = quiet_run(settings_for(*SMALL, "seed=1"))
    assert [r["reaching_rate"] for r in other] != [r["reaching_rate"] for r in lpa_rows]
    assert other[0]["seed"] == 1


def test_no_state_leaks_between_runs_in_one_process(tmp_path, settings_for, lpa_rows):
    """Other runs (other seeds, maps, robots) between two seed-0 runs change nothing."""
    for overrides in (("seed=7",), ("transfer=pa", "seed=3"), ("transfer=none",),
                      ("robot=three_link", "schedule=three_link"), ("explorer.k=1",)):
        quiet_run(settings_for(*SMALL, *overrides))
    assert quiet_run(settings_for(*SMALL)) == lpa_rows


def test_evaluation_points_cannot_be_changed_by_a_caller(settings_for):
    """The test points are cached per robot: the cached array must be read-only."""
    from kt.evaluate import evaluation_points

    points = evaluation_points(settings_for().robot.pair().target)
    with pytest.raises(ValueError):
        points[0, 0] = 99.0
    assert np.all(np.isfinite(points))


@pytest.mark.parametrize("parametric", [False, True])
def test_how_exploration_is_cut_changes_no_bit_of_motor_babbling_or_a_parametric_model(parametric):
    """Motor babbling's forward kinematics ran per piece (numpy's of one row and of many differ in
    the last bit), and the MLP's batches restarted at every evaluation: eval_every changed results."""
    from kt.explore import GoalBabbling
    from kt.models import MLPInverse, NearestNeighbourInverse
    from kt.robots import load_pair

    arm = load_pair("two_link").target
    samples = []
    for pieces in ([300], [1, 1, 3, 1, 50, 1, 60, 64, 119], [1] * 30 + [7] * 38 + [4]):
        model = NearestNeighbourInverse(k=3)
        explorer = GoalBabbling.create(arm, model, np.random.default_rng(0), motor_babbling=25)
        if parametric:
            explorer.explore(40)
            q, x, _ = model.samples()
            explorer.parametric = MLPInverse(arm.joint_limits, arm.reach, hidden=(8,)).partial_fit(q, x)
        for steps in pieces:
            explorer.explore(steps)
        samples.append(model.samples()[:2])
    for q, x in samples[1:]:
        np.testing.assert_array_equal(q, samples[0][0])
        np.testing.assert_array_equal(x, samples[0][1])


def test_the_transferred_weight_is_w_exp_minus_t_over_t_at_every_evaluation():
    """README: transferred samples weigh W exp(-t/T), t seconds after the transfer. At the end of
    an interval the weight is that of its end (it once lagged one step behind), whichever way
    exploration was cut; each step's query uses the weight at its own time."""
    from kt.explore import GoalBabbling
    from kt.models import TRANSFERRED, NearestNeighbourInverse
    from kt.robots import load_pair

    arm = load_pair("two_link").target
    weights = []
    for pieces in ([60], [1, 59], [30, 30]):
        model = NearestNeighbourInverse(k=3, transfer_weight=0.5)
        explorer = GoalBabbling.create(arm, model, np.random.default_rng(0))
        explorer.explore(40)
        q = arm.sample_joints(20, np.random.default_rng(1))
        model.partial_fit(q, arm.forward(q), group=TRANSFERRED)
        explorer.after_transfer(weight_decay_steps=100.0)
        assert model.group_weights_[TRANSFERRED] == 0.5  # at the transfer itself
        for steps in pieces:
            explorer.explore(steps)
        weights.append(model.group_weights_[TRANSFERRED])
        np.testing.assert_allclose(model.group_weights_[TRANSFERRED], 0.5 * np.exp(-60 / 100), rtol=1e-14)
    assert weights[0] == weights[1] == weights[2]


def test_motor_babbling_that_outlasts_the_transfer_ages_the_weight_and_forgets():
    """Random commands after the transfer are own steps too: they did not age the weight (0.335
    instead of 0.184 after 100 of them) and retired no transferred sample."""
    from kt.models import TRANSFERRED
    from kt.robots import load_pair

    arm = load_pair("two_link").target
    for pieces in ([100], [1, 59, 40]):
        # A radius that covers the whole scaled joint box: the first own command retires all.
        explorer, model, first = transfer_during_motor_babbling(
            arm, motor_babbling=200, own=40, transferred=20, decay_steps=100.0, radius=2.0)
        for steps in pieces:
            explorer.explore(steps)
        assert explorer.n_own == 140 and explorer.since_transfer == 100
        np.testing.assert_allclose(model.group_weights_[TRANSFERRED], 0.5 * np.exp(-1.0), rtol=1e-14)
        assert model.count(TRANSFERRED) == 0 and not model.active_[first:first + 20].any()


def test_incremental_evaluation_equals_a_fresh_one_through_growth_retirement_and_reweighting():
    """The Evaluator folds new samples into cached neighbourhoods and re-executes only the test
    points whose neighbours changed; every answer must equal ``reaching_errors`` bit for bit."""
    from kt.evaluate import Evaluator, evaluation_points, reaching_errors
    from kt.explore import GoalBabbling
    from kt.models import TRANSFERRED, NearestNeighbourInverse
    from kt.robots import load_pair

    arm = load_pair("three_link").target
    model = NearestNeighbourInverse(k=3)
    explorer = GoalBabbling.create(arm, model, np.random.default_rng(3))
    points = evaluation_points(arm, 0.05)
    evaluator = Evaluator(arm, model, points)
    rng = np.random.default_rng(4)
    steps = [1, 10, 60, 60, 300, 5, 60, 1000, 60, 60, 60, 5]  # merges and fresh searches (> 256)
    for i, chunk in enumerate(steps):
        explorer.explore(chunk)
        if i == 3:  # transferred samples with their own weight, then a new weight
            q = arm.sample_joints(50, rng)
            model.partial_fit(q, arm.forward(q), group=TRANSFERRED)
        if i == 5:  # between two small merges: only the weights say every point changed
            model.set_transfer_weight(0.25)
        if i == 6:  # retire some samples, neighbours of test points among them
            model.retire(rng.choice(model.n_stored, size=model.n_stored // 3, replace=False))
        if i in (9, 10, 11):  # retire a few cached neighbours between merges (forgetting), and
            # at 11 a sample of this very interval
            columns = np.arange(model.k)[None, :] < evaluator.found[:, None]
            cached = np.unique(evaluator.best_i[columns])  # only the columns in use
            model.retire(rng.choice(cached, size=5 * (i - 8), replace=False))
            if i == 11:
                model.retire(np.array([model.n_stored - 2]))
        np.testing.assert_array_equal(evaluator.errors(), reaching_errors(arm, model, points),
                                      err_msg=f"after step {i}")


@pytest.mark.parametrize("seed", range(4))
def test_candidate_pass_marks_exactly_the_test_points_a_sample_reaches(seed):
    """``_candidates`` searches a slice of the x-sorted test points per sample (and every point
    whose k-th neighbour is beyond the reach): it must mark exactly the points a brute-force pass
    marks, samples on the slice's edges, wide and narrow points, retired samples included."""
    from kt.evaluate import _candidates

    rng = np.random.default_rng(seed)
    points = rng.random((400, 2))
    reach = 0.05
    kth = rng.choice([0.0, 1e-4, reach * reach, 0.01, np.inf], size=len(points))
    at_kth = np.sqrt(np.minimum(kth[100:150], 1.0))  # as far in x as the k-th neighbour
    samples = np.concatenate([rng.random((150, 2)), points[:50] + [reach, 0.0],
                              points[50:100] - [reach, 0.0],
                              points[100:150] + np.stack([at_kth, np.zeros(50)], axis=1)])
    active = (rng.random(len(samples)) < 0.9).astype(np.uint8)
    order = np.argsort(points[:, 0], kind="stable")
    sx, sy, skth = (np.ascontiguousarray(a) for a in (points[order, 0], points[order, 1], kth[order]))
    wide = np.flatnonzero(skth > reach * reach)
    out = np.zeros(len(points), dtype=np.uint8)
    _candidates(samples, active, 0, len(samples), sx, sy, skth, wide, reach, out)
    d2 = ((samples[active == 1, None, :] - points[None, order, :]) ** 2).sum(axis=2)
    expected = (d2 <= skth[None, :]).any(axis=0)
    np.testing.assert_array_equal(out.astype(bool), expected)
    assert expected.sum() > 20 and (~expected).sum() > 20  # the case is not trivial either way


def test_a_degenerate_map_fit_is_logged_as_a_warning(settings_for, caplog):
    """METHOD.md: degenerate covariances are regularised with a clear warning; kt-run shows
    the map's warnings in the job's log at WARNING level, one line each."""
    with caplog.at_level("WARNING", logger="kt"):
        quiet_run(settings_for("robot=three_link", "schedule=three_link", "schedule.duration=300",
                               "schedule.eval_every=300", "schedule.transfer_at=300"))
    fits = [r for r in caplog.records if r.getMessage().startswith("domain map fit:")]
    assert fits and all(r.levelname == "WARNING" for r in fits)
    assert any("degenerate" in r.getMessage() for r in fits)


def test_a_memoised_map_fit_gives_the_run_a_fresh_fit_gives(settings_for, monkeypatch, caplog):
    """Sweeps fit the same map in many jobs (conditions that differ only after the fit): the
    second fit comes from the process's memo, and the run, its rows and its logged warnings are
    those of a fresh fit."""
    import kt.experiment as experiment

    fits = []
    real = experiment.make_map

    def counting(method, **params):
        fits.append(params.get("random_state"))
        return real(method, **params)

    monkeypatch.setattr(experiment, "make_map", counting)
    monkeypatch.setattr(experiment, "_FITS", type(experiment._FITS)())
    three = ("robot=three_link", "schedule=three_link", "schedule.duration=300",
             "schedule.eval_every=100", "schedule.transfer_at=200")
    runs = []
    for threshold in ("null", "0.02", "null"):
        caplog.clear()
        with caplog.at_level("WARNING", logger="kt"):
            rows = quiet_run(settings_for(*three, f"transfer.threshold={threshold}"))
        runs.append((rows, [r.getMessage() for r in caplog.records]))
    assert len(fits) == 1  # one fit for three jobs: the threshold acts after it
    assert runs[2] == runs[0]  # the hits: the same rows and the same warning lines
    assert any("degenerate" in line for line in runs[0][1])
    assert runs[1][0] != runs[0][0]  # the threshold still filters the memoised map's output
    monkeypatch.setattr(experiment, "_FITS", type(experiment._FITS)())
    assert quiet_run(settings_for(*three)) == runs[0][0]  # a fresh fit again: the same rows
    assert len(fits) == 2
    # The same seed, so the same random_state for the fit and as many correspondences, but other
    # exploration noise: other correspondences, so a new fit.
    quiet_run(settings_for(*three, "explorer.noise=0.1"))
    assert len(fits) == 3 and fits[2] == fits[0]


def test_a_memoised_map_is_a_copy(settings_for):
    """A caller that changes its map does not change the next caller's."""
    from kt.experiment import fit_domain_map

    rng = np.random.default_rng(0)
    z_source = rng.random((200, 4))
    z_target = z_source @ np.diag([1.0, 2.0, 0.5, 1.5]) + 0.1
    first, _ = fit_domain_map("pa", {}, z_source, z_target)
    first.__dict__.clear()  # the caller wrecks its copy
    second, _ = fit_domain_map("pa", {}, z_source, z_target)
    assert np.allclose(second.transform(z_source[:5]), z_target[:5])


def test_a_memoised_fit_sees_the_arrays_its_key_hashes():
    """The key hashes C-ordered bytes, so the fit runs on them too: the same numbers in Fortran
    order give the map a fresh fit on C-ordered arrays gives, hit or miss; a random_state that
    is not a plain value (a Generator) is never memoised."""
    import kt.experiment as experiment
    from kt.transfer import make_map

    rng = np.random.default_rng(1)
    z_source = rng.random((300, 5))
    z_target = z_source @ rng.random((5, 5)) + 0.1 * rng.random((300, 5))
    fresh = make_map("pa").fit(z_source, z_target).transform(z_source)
    experiment._FITS.clear()
    for _ in range(2):  # a miss, then a hit
        fitted, _ = experiment.fit_domain_map("pa", {}, np.asfortranarray(z_source),
                                              np.asfortranarray(z_target))
        np.testing.assert_array_equal(fitted.transform(z_source), fresh)
    before = len(experiment._FITS)
    params = dict(max_components=2, n_restarts=1, motor_dims=3,
                  random_state=np.random.default_rng(0))
    experiment.fit_domain_map("lpa", params, z_source, z_target)
    assert len(experiment._FITS) == before


def test_a_large_k_with_a_fine_evaluation_grid_is_refused(settings_for):
    """The evaluation keeps k neighbours per test point: explorer.k=1000 with 1 mm test points
    (401,047 of them for the three-link arm) would allocate 6.4 GB; it is refused up front, and
    explorer.k=1000 at the default spacing is not."""
    from kt.config import ConfigError

    three = ("robot=three_link", "schedule=three_link", "explorer.k=1000")
    with pytest.raises(ConfigError, match=r"evaluation\.spacing=0\.001 .*explorer\.k=1000.*401,047"):
        settings_for(*three, "evaluation.spacing=0.001")
    assert settings_for(*three).explorer.k == 1000


# ----------------------------------------------------------------------------- known answers
def test_reaching_rate_counts_errors_within_the_tolerance():
    from kt.evaluate import reaching_rate

    assert reaching_rate(np.array([0.0, 0.005, 0.01, 0.0101, 0.02, 0.5]), 0.01) == 0.5


def test_the_first_evaluation_executes_the_home_posture(settings_for):
    """At t = 0 the model is empty: every test point gets the centre of the joint ranges."""
    from kt.evaluate import evaluation_points

    settings = settings_for(*SCRATCH)
    first = run(settings)[0]
    arm = settings.robot.pair().target
    points = evaluation_points(arm, settings.evaluation.spacing)
    home = arm.limits_array.mean(axis=1, keepdims=True).T
    errors = np.linalg.norm(arm.forward(home) - points, axis=1)
    assert first["mean_error"] == pytest.approx(errors.mean(), rel=1e-12)
    assert first["reaching_rate"] == pytest.approx(np.mean(errors <= settings.evaluation.tolerance))


def test_a_stream_gives_the_same_rows_however_its_draws_are_cut():
    from kt.explore import Stream

    whole = Stream(np.random.default_rng(3), 2, block=4).take(11)
    cut = Stream(np.random.default_rng(3), 2, block=4)
    parts = np.vstack([cut.take(3), cut.take(5), cut.take(0), cut.take(3)])
    np.testing.assert_array_equal(parts, whole)
    # the generator's numbers in order, blocks of 4 rows or not
    np.testing.assert_array_equal(whole, np.random.default_rng(3).random((12, 2))[:11])


def test_the_transfer_happens_at_its_own_time_not_at_the_next_evaluation(settings_for):
    """By 60 s a transfer at 45 s has a map from 45 correspondences and 15 s of exploring with
    the transferred data; a transfer at 60 s has neither."""
    schedule = ("schedule.duration=90", "schedule.eval_every=30")
    at45 = quiet_run(settings_for(*schedule, "schedule.transfer_at=45"))
    at60 = quiet_run(settings_for(*schedule, "schedule.transfer_at=60"))
    assert at45[2]["n_transferred"] == at60[2]["n_transferred"] > 0  # n_source: duration x rate
    assert at45[2]["transfer_accuracy"] != at60[2]["transfer_accuracy"]
    assert at45[2]["mean_error"] != at60[2]["mean_error"]


def test_goal_babbling_learns_the_two_link_arm_from_scratch(settings_for):
    """README (Choices): two-link scratch reaches 0.497 at 1000 s over 10 seeds (METHOD.md's
    calibration: 0.48). One seed here; commands that ignored the model would stay near 0."""
    rows = run(settings_for("transfer=none", "schedule.duration=1000", "schedule.eval_every=250"))
    rates = [r["reaching_rate"] for r in rows]
    assert rates == sorted(rates), rates
    assert rates[0] < 0.05 and 0.44 <= rates[-1] <= 0.56, rates


def test_the_remedies_for_inaccurate_transferred_data_act(settings_for):
    """Issue 7's options, each against the plain LPA transfer of the same seed and schedule."""
    schedule = ("schedule.duration=120", "schedule.eval_every=30", "schedule.transfer_at=30")
    plain = quiet_run(settings_for(*schedule))
    counts = [r["n_transferred"] for r in plain]
    assert counts[0] == 0 and len(set(counts[1:])) == 1 and counts[1] > 0
    # own commands retire the transferred samples near them: fewer stay active as exploration goes
    forget = [r["n_transferred"] for r in quiet_run(settings_for(*schedule, "transfer.forget_radius=0.05"))]
    assert forget[1] <= counts[1] and forget[1:] == sorted(forget[1:], reverse=True)
    assert forget[-1] < forget[1]
    # a light weight keeps the samples and changes predictions where own and transferred mix
    light = quiet_run(settings_for(*schedule, "transfer.weight=0.01"))
    assert [r["n_transferred"] for r in light] == counts
    assert light[1]["mean_error"] != plain[1]["mean_error"]
    # a decaying weight starts at the full weight: equal at the transfer, different later
    decay = quiet_run(settings_for(*schedule, "transfer.weight_decay=10"))
    assert decay[1]["mean_error"] == plain[1]["mean_error"]
    assert decay[-1]["mean_error"] != plain[-1]["mean_error"]
    # the density filter keeps part of the mapped data
    dense = quiet_run(settings_for(*schedule, "transfer.filter=density"))
    assert 0.0 < dense[1]["reuse_fraction"] < 1.0 and dense[1]["n_transferred"] < counts[1]
    # a parametric model takes over prediction after the transfer
    mlp = quiet_run(settings_for(*schedule, "transfer.inverse_model=mlp", "transfer.mlp_epochs=1"))
    assert_no_nan(mlp)
    before = [{k: v for k, v in r.items() if k != "label"} for r in (mlp[0], plain[0])]
    assert mlp[0]["label"].endswith(" mlp") and before[0] == before[1]
    assert mlp[-1]["mean_error"] != plain[-1]["mean_error"]


def test_the_nearest_neighbour_remedies_do_nothing_under_the_mlp_as_its_warning_says(settings_for):
    """Under transfer.inverse_model=mlp, forget_radius is named as having no effect, and the
    results record none of it; yet with motor babbling past the transfer it retired transferred
    samples and moved n_transferred (a review: a sweep's twin-copy then took the wrong rows)."""
    schedule = ("schedule.duration=90", "schedule.eval_every=30", "schedule.transfer_at=30",
                "explorer.motor_babbling=90", "transfer.inverse_model=mlp", "transfer.mlp_epochs=1")
    plain = quiet_run(settings_for(*schedule))
    remedied = quiet_run(settings_for(*schedule, "transfer.forget_radius=0.3", "transfer.weight_decay=10",
                                      "transfer.weight=0.5"))
    assert [r["n_transferred"] for r in plain] == [r["n_transferred"] for r in remedied]
    assert plain == remedied and plain[-1]["n_transferred"] > 0


def test_a_transfer_option_in_a_run_without_transfer_is_named_in_a_warning(settings_for, caplog):
    with caplog.at_level("WARNING", logger="kt"):
        run(settings_for(*SCRATCH, "transfer.threshold=0.005", "transfer.weight=0.5"))
        run(settings_for(*SCRATCH))
        # Every transfer option, the density filter too (a sweep over transfer=none,lpa with it).
        run(settings_for(*SCRATCH, "transfer.filter=density", "transfer.c_min=0.01"))
        run(settings_for(*SCRATCH, "transfer.source_data=babbling"))
        # A sweep over transfer=none,pa and transfer times runs the same scratch job once per time.
        run(settings_for(*SCRATCH, "schedule.transfer_at=30"))
    said = [r.getMessage() for r in caplog.records if "no effect" in r.getMessage()]
    assert said == ["transfer=none transfers nothing, so transfer.threshold=0.005, "
                    "transfer.weight=0.5 have no effect",
                    "transfer=none transfers nothing, so transfer.c_min=0.01, "
                    "transfer.filter='density' have no effect",
                    "transfer=none transfers nothing, so transfer.source_data='babbling' has no effect",
                    "transfer=none transfers nothing, so schedule.transfer_at=30.0 has no effect"]


def test_options_that_do_nothing_in_a_run_are_named_in_warnings(settings_for, caplog):
    """Options with no effect here (LPA's under PA, the density filter's without it, the
    workspace raster's with box goals) and motor babbling that fills the run: one warning each."""
    with caplog.at_level("WARNING", logger="kt"):
        run(settings_for(*SMALL, "transfer=pa"))
        assert not caplog.records
        run(settings_for(*SMALL, "transfer=pa", "transfer.c_min=0.5", "transfer.max_components=3",
                         "transfer.filter_quantile=0.3", "explorer.goal_cell=5",
                         "explorer.motor_babbling=60"))
    assert [r.getMessage() for r in caplog.records if not r.getMessage().startswith("domain map")] == [
        "transfer.c_min=0.5, transfer.max_components=3 have no effect with transfer=pa (they are "
        "LPA's options; PA fits one map)",
        "transfer.filter_quantile=0.3 has no effect with transfer.filter=none (it is the density "
        "filter's)",
        "explorer.goal_cell=5.0 has no effect with explorer.goal_region=box (it is the workspace "
        "raster's cell)",
        "explorer.motor_babbling=60 covers the whole run (60 samples): every command is random, none "
        "comes from goal babbling"]


def test_a_coarse_evaluation_grid_and_a_huge_noise_are_named_in_warnings(settings_for, caplog):
    """Legal but odd values run, and the log says what they do to the numbers."""
    with caplog.at_level("WARNING", logger="kt"):
        run(settings_for(*SCRATCH))
        assert not caplog.records
        run(settings_for(*SCRATCH, "evaluation.spacing=10", "explorer.noise=3"))
    said = [r.getMessage() for r in caplog.records]
    assert len(said) == 2, said
    coarse = said[0]
    assert coarse.startswith("evaluation.spacing=10 m leaves ") and "test point" in coarse
    count = int(coarse.split(" leaves ")[1].split()[0])
    assert 1 <= count < 100 and f"steps of {100 / count:.0f} %" in coarse
    assert said[1].startswith("explorer.noise=3 is a standard deviation of 3 joint ranges")
    caplog.clear()
    with caplog.at_level("WARNING", logger="kt"):  # an impossible schedule ran unremarked
        run(settings_for(*SMALL, "schedule.eval_every=60"))  # the end alone, as asked: no warning
        rows = run(settings_for(*SMALL, "schedule.eval_every=100"))
    assert [r["time"] for r in rows] == [0.0, 60.0]
    assert [r.getMessage() for r in caplog.records if not r.getMessage().startswith("domain map")] == [
        "schedule.eval_every=100 s is longer than schedule.duration=60 s: the run is evaluated at 0 s "
        "and at its end only, so the report has no point just after the transfer to measure its lift at"]


def test_a_tolerance_wider_than_the_arm_and_narrower_source_limits_are_named_in_warnings(settings_for,
                                                                                         caplog):
    """A 3 mm arm with the 1 cm tolerance reached every test point with an empty model; source
    limits that do not hold the target's make impossible replays (q_s = q_t), silently."""
    with caplog.at_level("WARNING", logger="kt"):
        run(settings_for(*SCRATCH))
        run(settings_for(*SCRATCH, "robot.name=tiny", "robot.source.lengths=[0.001,0.001]",
                         "robot.target.lengths=[0.002,0.001]"))
        run(settings_for(*SMALL, "robot.name=narrow", "robot.source.joint_limits=[[-0.5,0],[0.4,1.0]]"))
        run(settings_for(*SCRATCH, "robot.name=narrow",
                         "robot.source.joint_limits=[[-0.5,0],[0.4,1.0]]"))  # nothing is replayed
    said = [r.getMessage() for r in caplog.records if r.getMessage().startswith(("evaluation.tolerance",
                                                                                   "robot.source"))]
    assert said == [
        "evaluation.tolerance=0.01 m is at least the target's reach across (2 x 0.003 m): any command "
        "lands within it of every test point, so the reaching rate is 1 from the start",
        "robot.source.joint_limits[0]=[-0.5, 0] does not hold robot.target.joint_limits[0]=[-1.5708, 0]; "
        "robot.source.joint_limits[1]=[0.4, 1] does not hold robot.target.joint_limits[1]=[0.4, 2.9]: "
        "the correspondences replay the target's commands on the source (q_s = q_t), so some are "
        "replays of commands outside the source's limits"], said


def test_limits_in_degrees_and_goal_cells_larger_than_the_arm_are_named_in_warnings(settings_for,
                                                                                   caplog):
    """Both ran without a word: degrees as radians gave a reaching rate of 0, a 5 m goal cell a
    region far outside the workspace."""
    with caplog.at_level("WARNING", logger="kt"):
        run(settings_for(*SCRATCH, "explorer.goal_region=workspace"))
        assert not caplog.records
        run(settings_for(*SCRATCH, "robot.name=deg",
                         "robot.target.joint_limits=[[-90,0],[23,166]]",
                         "robot.source.joint_limits=[[-1.5,0],[0.4,166]]"))
        run(settings_for(*SCRATCH, "explorer.goal_region=workspace", "explorer.goal_cell=5"))
    said = [r.getMessage() for r in caplog.records]
    assert said == [
        "robot.source.joint_limits[1]=[0.4, 166], robot.target.joint_limits[0]=[-90, 0], "
        "robot.target.joint_limits[1]=[23, 166] reach beyond a full turn (2 pi = 6.283): joint limits "
        "are radians (degrees? [-90, 90] degrees is [-1.5708, 1.5708])",
        "explorer.goal_cell=5 m is at least the target's reach (1.1 m): the workspace goal region is a "
        "few such cells, far larger than the workspace (cells of a few cm, the default 0.02 m, follow "
        "its shape)"], said


def test_goal_cells_finer_than_the_joint_grid_fills_are_named_in_a_warning(settings_for, caplog):
    """A 3 mm cell left 15 % as many gaps again inside the two-link workspace region and a 1 mm
    cell held one grid position each, both without a word; 5 mm cells fill it."""
    from kt.explore import GoalRegion
    from kt.robots import load_pair

    from kt.experiment import _unfilled
    from kt.robots import PlanarArm

    arm = load_pair("two_link").target
    assert GoalRegion(arm, "workspace", 0.005).gap_fraction() == 0.0
    assert GoalRegion(arm, "workspace", 0.003).gap_fraction() > 0.1
    assert GoalRegion(arm, "box").gap_fraction() == 0.0
    three = GoalRegion(load_pair("three_link").target, "workspace", 0.005)  # 6.4 % gaps
    assert _unfilled(three.cells, three.positions, 3).startswith("6 % as many empty cells again")
    # One joint: 2000 positions 9.4 mm apart on an arc fill a band of 2 cm cells (a review found
    # the two-joint rule warned there); a fine cell over a 2 km arm is not a dense grid of cells
    # (it took terabytes).
    arc = GoalRegion(PlanarArm([3.0], [[-3.1416, 3.1416]]), "workspace", 0.02)
    assert len(arc.cells) > arc.positions // 2 and _unfilled(arc.cells, arc.positions, 1) is None
    huge = GoalRegion(PlanarArm([1000.0, 1000.0], [[-1.5, 0.0], [0.4, 2.9]]), "workspace", 1e-6)
    assert huge.gap_fraction() == 0.0 and len(huge.cells) == huge.positions
    with caplog.at_level("WARNING", logger="kt"):
        run(settings_for(*SCRATCH, "explorer.goal_region=workspace", "explorer.goal_cell=0.005"))
        assert not caplog.records
        for cell in (0.003, 0.001):
            run(settings_for(*SCRATCH, "explorer.goal_region=workspace", f"explorer.goal_cell={cell}"))
    said = [r.getMessage() for r in caplog.records]
    assert len(said) == 2, said
    start = "m is finer than the joint grid the workspace goal region comes from (90000 positions) can fill: "
    assert said[0] == ("explorer.goal_cell=0.003 " + start + "15 % as many empty cells again lie inside "
                       "it, gaps where no goal falls (explorer.goal_cell=0.006 fills it)")
    assert said[1] == ("explorer.goal_cell=0.001 " + start + "its 90000 cells hold about one grid "
                       "position each, so goals fall only around the positions (explorer.goal_cell=0.008 "
                       "fills it)")


def test_run_in_python_checks_its_settings_as_kt_run_does():
    """kt.experiment.run(Settings(...)) ran a negative noise and a transfer after the end (labelled
    lpa@400, nothing transferred) without a word."""
    from kt.config import ConfigError, ExplorerConfig, ScheduleConfig, Settings

    with pytest.raises(ConfigError, match=r"explorer\.noise=-0\.1"):
        run(Settings(explorer=ExplorerConfig(noise=-0.1)))
    with pytest.raises(ConfigError, match=r"schedule\.transfer_at=400"):
        run(Settings(schedule=ScheduleConfig(duration=300, transfer_at=400)))


def test_a_spacing_finer_than_the_joint_grid_is_named_in_a_warning(settings_for, caplog):
    """Below the grid's own resolution the test points stop being one per cell."""
    with caplog.at_level("WARNING", logger="kt"):
        run(settings_for(*SCRATCH, "evaluation.spacing=0.0005"))
    said = [r.getMessage() for r in caplog.records]
    assert len(said) == 1 and said[0].startswith("evaluation.spacing=0.0005 m is finer than the joint "
                                                 "grid the test points come from (160000 positions)")


# ----------------------------------------------------------------------------- maps of one's own
def test_a_map_class_of_ones_own_runs_as_kts_would(settings_for):
    """transfer.map_class plugs in a domain map without editing kt: kt's own Procrustes map under
    another name gives transfer=pa's rows exactly, and map_params reach the class."""
    pa = quiet_run(settings_for(*SMALL, "transfer=pa"))
    mine = quiet_run(settings_for(*SMALL, "transfer=pa", "transfer.method=mypa",
                                  "transfer.map_class=maps_of_our_own.WrappedPA"))
    assert [r.pop("label") for r in mine] == ["mypa@30"] * len(mine)
    assert [{**r, "transfer": "pa"} for r in mine] == [{k: v for k, v in r.items() if k != "label"} for r in pa]
    shifted = [quiet_run(settings_for(*SMALL, "transfer=pa", "transfer.method=shift",
                                      "transfer.map_class=maps_of_our_own.Shift",
                                      f"+transfer.map_params.scale={scale}")) for scale in (0.0, 1.0)]
    assert shifted[0][-1]["mean_error"] != shifted[1][-1]["mean_error"]  # the scale reached Shift
    settings = settings_for(*SMALL, "transfer=pa", "transfer.method=shift",
                            "transfer.map_class=maps_of_our_own.Shift", "+transfer.map_params.scale=0.5")
    assert settings.science()["transfer.map_params.scale"] == 0.5
    assert settings.config_hash() != settings_for(*SMALL, "transfer=pa", "transfer.method=shift",
                                                  "transfer.map_class=maps_of_our_own.Shift").config_hash()


def test_every_map_of_a_seed_transfers_the_same_source_data(settings_for, monkeypatch):
    """PA, LPA and a map of one's own (with or without random_state) see one source draw per seed,
    so two maps' runs differ by the map alone; another seed draws other data."""
    import kt.experiment

    drawn, seeds = [], []
    real, real_fit = kt.experiment.source_data, kt.experiment.fit_domain_map
    monkeypatch.setattr(kt.experiment, "source_data", lambda *a: drawn.append(real(*a)) or drawn[-1])
    monkeypatch.setattr(kt.experiment, "fit_domain_map",
                        lambda method, params, *a: seeds.append(params.get("random_state")) or real_fit(method, params, *a))
    for overrides in (("transfer=pa",), ("transfer=lpa",),
                      ("transfer=pa", "transfer.method=mypa", "transfer.map_class=maps_of_our_own.WrappedPA"),
                      ("transfer=pa", "transfer.method=shift", "transfer.map_class=maps_of_our_own.Shift"),
                      ("transfer=pa", "seed=1")):
        quiet_run(settings_for(*SMALL, *overrides))
    assert len(drawn) == 5
    for other in drawn[1:4]:
        np.testing.assert_array_equal(other, drawn[0])
    assert not np.array_equal(drawn[4], drawn[0])
    # LPA's mixture seed is the transfer stream's first draw, as before (LPA's rows unchanged).
    transfer_stream = np.random.default_rng(np.random.SeedSequence(0)).spawn(3)[1]
    assert seeds[:4] == [None, int(transfer_stream.integers(2**31 - 1)), None, None], seeds


@pytest.mark.parametrize("overrides, message", [
    (("transfer.method=mine", "transfer.map_class=maps_of_our_own.Missing"),
     "transfer.map_class='maps_of_our_own.Missing' is not allowed: module maps_of_our_own has no Missing"),
    (("transfer.method=mine", "transfer.map_class=no_such_module.Map"),
     "transfer.map_class='no_such_module.Map' is not allowed: cannot import no_such_module"),
    (("transfer.method=mine", "transfer.map_class=maps_of_our_own.NOT_A_CLASS"),
     "transfer.map_class='maps_of_our_own.NOT_A_CLASS' is not allowed: maps_of_our_own.NOT_A_CLASS "
     "is not a class with fit(z_source, z_target) and transform(z)"),
    (("transfer=pa", "transfer.map_class=maps_of_our_own.Shift"),
     "transfer.method='pa' is not allowed: with transfer.map_class=maps_of_our_own.Shift give the "
     "method a name of its own"),
    (("transfer.method=mine",), "transfer.method='mine' is not allowed: valid transfer methods: none, "
     "pa, lpa (or a name of your own with transfer.map_class)"),
    (("transfer=pa", "+transfer.map_params.scale=2"),
     "transfer.map_params={'scale': 2} is not allowed: they are the keyword arguments of "
     "transfer.map_class, which is not set"),
    (("transfer.method=shift", "transfer.map_class=maps_of_our_own.Shift", "transfer.filter=density"),
     "transfer.filter='density' is not allowed: the density filter needs transfer=lpa"),
    # An inverse model of one's own (explorer.model_class): refused before the run as well.
    (("explorer.model_class=models_of_our_own.Missing",),
     "explorer.model_class='models_of_our_own.Missing' is not allowed: module models_of_our_own has no Missing"),
    (("explorer.model_class=no_such_module.Model",),
     "explorer.model_class='no_such_module.Model' is not allowed: cannot import no_such_module for "
     "the inverse model class no_such_module.Model"),
    (("explorer.model_class=models_of_our_own.NOT_A_CLASS",),
     "explorer.model_class='models_of_our_own.NOT_A_CLASS' is not allowed: models_of_our_own.NOT_A_CLASS "
     "is not a class with predict(x) and partial_fit(q, x)"),
    (("explorer.model_class=Affine",),
     "explorer.model_class='Affine' is not allowed: 'Affine' is not an import path of a class (give "
     "package.module.Class"),
    (("explorer.model_class=models_of_our_own.NeedsWidth",),
     "explorer.model_params={} is not allowed: models_of_our_own.NeedsWidth(**model_params) failed: "
     "TypeError"),
    (("explorer.model_class=models_of_our_own.Affine", "+explorer.model_params.kk=1"),
     "explorer.model_params={'kk': 1} is not allowed: models_of_our_own.Affine(**model_params) failed: "
     "TypeError"),
    (("explorer.model_batch=0",), "explorer.model_batch=0 is not allowed: it must be an integer >= 1"),
    (("explorer.model_class=models_of_our_own.Affine", "transfer.inverse_model=mlp"),
     "transfer.inverse_model='mlp' is not allowed: with explorer.model_class=models_of_our_own.Affine "
     "the run's inverse model is that class from the start"),
])
def test_a_class_of_ones_own_that_cannot_work_is_one_sentence(settings_for, overrides, message):
    from kt.config import ConfigError

    with pytest.raises(ConfigError) as raised:
        settings_for(*SMALL, *overrides)
    assert str(raised.value).startswith(message), str(raised.value)


@pytest.mark.parametrize("overrides, message", [
    (("+transfer.map_params.kk=3",), "transfer.map_params={'kk': 3} is not allowed: "
     "maps_of_our_own.Shift(**map_params) failed: TypeError: "),
    (("transfer.map_class=maps_of_our_own.NeedsScale",), "transfer.map_params={} is not allowed: "
     "maps_of_our_own.NeedsScale(**map_params) failed: TypeError: "),
])
def test_map_params_the_class_cannot_take_are_refused_before_the_run(settings_for, overrides, message):
    """They failed at the transfer, after the exploration before it, with a TypeError traceback."""
    from kt.config import ConfigError

    with pytest.raises(ConfigError) as raised:
        settings_for(*SMALL, "transfer=pa", "transfer.method=mine",
                     "transfer.map_class=maps_of_our_own.Shift", *overrides)
    assert str(raised.value).startswith(message), str(raised.value)


@pytest.mark.parametrize("name, message", [
    ("ForgetsToReturnSelf", "fit(z_source, z_target) returned None, not the fitted map"),
    ("WrongShape", "transform returned shape (500, 2) for 500 rows [q, x]; it must return one row of 4"),
    ("GivesNaN", "transform returned NaN or infinite values in 1 of 500 rows"),
])
def test_a_map_class_that_misbehaves_at_the_transfer_is_one_sentence(settings_for, name, message):
    """Tracebacks from deep inside kt (AttributeError, a numpy broadcast error, 'x_true contains
    NaN'), which named neither the class nor what it returned."""
    from kt.config import ConfigError

    with pytest.raises(ConfigError, match=re.escape(f"transfer.map_class=maps_of_our_own.{name}: {message}")):
        quiet_run(settings_for(*SMALL, "transfer=pa", "transfer.method=mine", "transfer.n_source=500",
                               f"transfer.map_class=maps_of_our_own.{name}"))


def test_a_class_taking_random_state_and_motor_dims_gets_them_as_lpa_does(settings_for):
    """kt's LPA under another name gave 0.696 where transfer=lpa gave 0.686: it got neither the
    number of joints nor LPA's per-run seed (and so other source data). Now it equals lpa's rows."""
    lpa = quiet_run(settings_for(*SMALL))
    mine = quiet_run(settings_for(*SMALL, "transfer.method=mylpa",
                                  "transfer.map_class=maps_of_our_own.WrappedLPA"))
    assert [r.pop("label") for r in mine] == ["mylpa@30"] * len(mine)
    assert [{**r, "transfer": "lpa"} for r in mine] == [{k: v for k, v in r.items() if k != "label"} for r in lpa]


def test_a_class_is_checked_with_the_robots_number_of_joints(settings_for):
    """The check made the class with motor_dims=2 whatever the robot: three gains for the
    three-link arm were refused, two passed and the run failed at the transfer."""
    from kt.config import ConfigError

    three = ("robot=three_link", "schedule=three_link", "schedule.duration=300",
             "schedule.eval_every=100", "schedule.transfer_at=200", "transfer=pa", "transfer.method=pj",
             "transfer.map_class=maps_of_our_own.PerJoint")
    rows = quiet_run(settings_for(*three, "++transfer.map_params.gains=[1,1,1]"))
    assert rows[-1]["n_transferred"] > 0  # fitted with motor_dims=3 (fit checks the columns)
    with pytest.raises(ConfigError, match=r"PerJoint\(\*\*map_params\) failed: ValueError: gains "
                                          r"needs one value per joint \(3\)"):
        settings_for(*three, "++transfer.map_params.gains=[1,1]")


def test_a_fit_that_raises_is_one_sentence_naming_the_class(settings_for):
    from kt.config import ConfigError

    with pytest.raises(ConfigError, match=r"^transfer.map_class=maps_of_our_own.FailsToFit: making or "
                                          r"fitting the map failed: RuntimeError at maps_of_our_own.py:\d+: "
                                          r"singular matrix$"):
        quiet_run(settings_for(*SMALL, "transfer=pa", "transfer.method=mine",
                               "transfer.map_class=maps_of_our_own.FailsToFit"))
    # transform and log_density too: they printed a traceback.
    with pytest.raises(ConfigError, match=r"^transfer.map_class=maps_of_our_own.FailsToTransform: transform "
                                          r"failed: ValueError at maps_of_our_own.py:\d+: no such rows$"):
        quiet_run(settings_for(*SMALL, "transfer=pa", "transfer.method=mine",
                               "transfer.map_class=maps_of_our_own.FailsToTransform"))


@pytest.mark.parametrize("name, problem", [("DensityNaN", r"log_density returned NaN or \+inf in \d+ of \d+ rows"),
                                           ("DensityScalar", r"log_density returned shape \(\) for \d+ rows")])
def test_a_log_density_of_the_wrong_shape_or_nan_is_one_sentence(settings_for, name, problem):
    """NaN dropped every transferred point and a scalar kept every one, both without a word."""
    from kt.config import ConfigError

    with pytest.raises(ConfigError, match=rf"^transfer.map_class=maps_of_our_own.{name}: {problem}"):
        quiet_run(settings_for(*SMALL, "transfer.method=mylpa", "transfer.filter=density",
                               f"transfer.map_class=maps_of_our_own.{name}"))


def test_a_scratch_job_of_a_map_parameter_sweep_runs(settings_for):
    """transfer=none,mine with a map parameter swept: the scratch jobs failed ('map_params ...
    map_class is not set'); under transfer=none every transfer option is ignored, with a warning."""
    settings = settings_for(*SCRATCH, "+transfer.map_params.k=3")
    assert settings.run_label == "scratch" and "transfer.map_params" in " ".join(settings.ineffective_options())
    assert settings.science() == settings_for(*SCRATCH).science()


def test_the_density_filter_takes_a_map_class_with_log_density(settings_for):
    settings = settings_for(*SMALL, "transfer.method=mylpa", "transfer.filter=density",
                            "transfer.map_class=maps_of_our_own.WrappedLPA")
    assert settings.run_label == "mylpa@30 density=0.05"


# ----------------------------------------------------------------------- inverse models of one's own
OWN_MODEL = ("schedule.duration=300", "schedule.eval_every=30", "schedule.transfer_at=90")


@pytest.mark.parametrize("transfer", ["none", "lpa"])
def test_kts_own_model_as_a_model_of_ones_own_gives_the_default_runs_rows(settings_for, transfer):
    """explorer.model_class plugs an inverse model in: kt's nearest-neighbour model behind the
    plain predict/partial_fit interface sees the same goals, noise and samples, so its run is the
    compiled default's, the transferred samples included (positions come from numpy's forward
    kinematics there, the compiled loop's elsewhere: the last bit of mean_error may differ)."""
    default = quiet_run(settings_for(*OWN_MODEL, f"transfer={transfer}"))
    mine = quiet_run(settings_for(*OWN_MODEL, f"transfer={transfer}",
                                  "explorer.model_class=models_of_our_own.WrappedKNN"))
    assert len(mine) == len(default) == 11
    for a, b in zip(default, mine):
        assert b["mean_error"] == pytest.approx(a["mean_error"], rel=1e-12, abs=0)
        assert {k: v for k, v in a.items() if k != "mean_error"} == {k: v for k, v in b.items() if k != "mean_error"}
    assert default[-1]["n_transferred"] == (300 if transfer == "lpa" else 0)


def test_a_model_of_ones_own_decides_the_curve(settings_for):
    """The class predicts every goal and every test point: an affine least-squares model learns
    far less than k-NN; model_params reach it; its seed comes from the run's seed."""
    knn = quiet_run(settings_for(*OWN_MODEL))
    affine = quiet_run(settings_for(*OWN_MODEL, "explorer.model_class=models_of_our_own.Affine"))
    assert affine[-1]["reaching_rate"] < knn[-1]["reaching_rate"] / 3
    assert affine[-1]["n_own"] == 300 and affine[-1]["n_transferred"] == 300
    ridged = quiet_run(settings_for(*OWN_MODEL, "explorer.model_class=models_of_our_own.Affine",
                                    "+explorer.model_params.ridge=1e6"))
    assert ridged[-1]["mean_error"] != affine[-1]["mean_error"]
    seeded = [quiet_run(settings_for(*OWN_MODEL, "explorer.model_class=models_of_our_own.Seeded",
                                     "transfer=none", f"seed={seed}")) for seed in (0, 0, 1)]
    assert seeded[0] == seeded[1] and seeded[0][-1]["mean_error"] != seeded[2][-1]["mean_error"]


def test_a_model_drawing_from_the_global_generator_is_warned_of(settings_for, caplog):
    """kt seeds no global generator (a library should not): a class that draws from numpy's does
    not repeat for a seed, and the run says so; one that draws from its random_state is quiet."""
    for model, warned in (("GlobalNoise", True), ("GlobalInit", True), ("Seeded", False)):
        caplog.clear()
        with caplog.at_level("WARNING", logger="kt"):
            run(settings_for(*OWN_MODEL, f"explorer.model_class=models_of_our_own.{model}", "transfer=none"))
        said = [r.getMessage() for r in caplog.records if "global random generator" in r.getMessage()]
        assert said == ([f"explorer.model_class=models_of_our_own.{model} drew from numpy's or Python's "
                         "global random generator, which kt does not seed: its runs do not repeat for a "
                         "seed (draw from the random_state its constructor can take)"] if warned else [])


def test_a_model_of_ones_own_learns_in_batches_however_the_schedule_cuts_them(settings_for):
    """explorer.model_batch goals are predicted before the model learns from their samples; an
    evaluation inside a batch changes no later row."""
    def rows(*extra):
        return quiet_run(settings_for("schedule.duration=300", "explorer.model_batch=7", "transfer=none",
                                      "explorer.model_class=models_of_our_own.WrappedKNN", *extra))

    coarse, fine = rows("schedule.eval_every=60"), rows("schedule.eval_every=20")
    assert [r for r in fine if r["time"] % 60 == 0] == coarse
    one_by_one = quiet_run(settings_for("schedule.duration=300", "schedule.eval_every=60", "transfer=none",
                                        "explorer.model_class=models_of_our_own.WrappedKNN"))
    assert one_by_one[-1]["mean_error"] != coarse[-1]["mean_error"]  # the batch changed the exploration


@pytest.mark.parametrize("model, message", [
    ("WrongShape", "explorer.model_class=models_of_our_own.WrongShape: predict returned shape (1, 1) "
     "for 1 position; it must return one row of 2 joint angles per position"),
    ("Words", "explorer.model_class=models_of_our_own.Words: predict returned list that is not an "
     "array of numbers"),
    ("Fails", "explorer.model_class=models_of_our_own.Fails: partial_fit failed: ValueError at "
     "models_of_our_own.py:"),
])
def test_a_model_class_that_fails_in_the_run_ends_it_in_one_sentence(settings_for, model, message):
    from kt.config import ConfigError

    with pytest.raises(ConfigError) as raised:
        run(settings_for(*OWN_MODEL, f"explorer.model_class=models_of_our_own.{model}"))
    assert str(raised.value).startswith(message), str(raised.value)
    if model == "Fails":
        assert str(raised.value).endswith(": no room for these samples")


def test_options_of_kts_model_under_a_model_of_ones_own_are_warned_of(settings_for, caplog):
    """k, weights and the remedies act on kt's nearest-neighbour model; model_batch on a model of
    one's own. Each is named where it does nothing, and left out of the recorded settings."""
    mine = settings_for(*OWN_MODEL, "explorer.model_class=models_of_our_own.Affine", "explorer.k=5",
                        "transfer.weight=0.5")
    said = mine.ineffective_options()
    assert any(s.startswith("explorer.k=5 has no effect with explorer.model_class=models_of_our_own.Affine")
               for s in said), said
    assert any(s.startswith("transfer.weight=0.5 has no effect with explorer.model_class=") for s in said), said
    assert "explorer.k" not in mine.science() and mine.science()["explorer.model_class"] == "models_of_our_own.Affine"
    assert mine.run_label == "lpa@90"  # no w=0.5: the weight does nothing here
    # A sweep over explorer.model_class=null,mymodels.Mine shares the class's parameters with
    # kt's model: its jobs were refused, now they are warned of like any option without effect.
    knn = settings_for(*OWN_MODEL, "explorer.model_batch=4", "+explorer.model_params.ridge=2")
    assert knn.ineffective_options() == ["explorer.model_batch=4, explorer.model_params={'ridge': 2} have "
                                         "no effect with kt's nearest-neighbour model (for a model of "
                                         "one's own, explorer.model_class)"]
    assert not any(k.startswith("explorer.model_params") for k in knn.science())  # no effect: not recorded
    big = settings_for(*OWN_MODEL, "explorer.model_class=models_of_our_own.Affine", "explorer.model_batch=500")
    assert big.ineffective_options() == [
        "explorer.model_batch=500 is more than the run's 290 goal-babbling steps: "
        "models_of_our_own.Affine never learns from its own goal-babbling samples, only from the 10 "
        "motor-babbling ones (and any transferred)"]
    from models_of_our_own import Affine  # the class itself, from Python: its import path
    from kt.config import ConfigError, Settings
    assert Settings(explorer={"model_class": Affine}).validate().explorer.model_class == "models_of_our_own.Affine"
    with pytest.raises(ConfigError, match=r"^explorer.model_params=None is not allowed: it must be a mapping"):
        Settings(explorer={"model_class": Affine, "model_params": None}).validate()
    assert "explorer.model_class" not in settings_for(*OWN_MODEL).science()


# ------------------------------------------------------------------ from a mutation audit
def test_the_density_filter_keeps_the_typical_points_and_accuracy_uses_the_tolerance(settings_for):
    """A filter keeping the least typical points (>= turned <=) and a transfer accuracy counted
    at a fixed 0.01 m passed every test: reuse stayed between 0 and 1, and the tolerance was
    always 0.01."""
    dense = quiet_run(settings_for(*OWN_MODEL, "transfer.filter=density"))
    assert dense[-1]["reuse_fraction"] > 0.5  # 0.69 here; the least typical side keeps < 0.35
    accuracy = {t: quiet_run(settings_for(*OWN_MODEL, "transfer=pa", f"evaluation.tolerance={t}"))[-1]
                ["transfer_accuracy"] for t in (0.01, 0.05)}
    assert accuracy[0.01] < 0.7 and accuracy[0.05] > accuracy[0.01]  # 0.49 and 1.0 here


def test_weight_decay_is_seconds_and_motor_babbling_is_its_number_of_commands(settings_for):
    """transfer.weight_decay is in seconds: at explorer.rate=2 it is twice as many steps (only
    rate 1 was ever run); and exactly explorer.motor_babbling commands are random, the first
    rows of the motor stream (one fewer passed)."""
    from kt.experiment import transfer
    from kt.explore import GoalBabbling, Stream
    from kt.models import NearestNeighbourInverse

    settings = settings_for(*OWN_MODEL, "explorer.rate=2", "transfer.weight_decay=10")
    pair = settings.robot.pair()
    model = NearestNeighbourInverse()
    explorer = GoalBabbling.create(pair.target, model, np.random.default_rng(3), motor_babbling=10)
    explorer.explore(11)
    _, _, motor_rng = np.random.default_rng(3).spawn(3)
    limits = pair.target.limits_array
    expected = limits[:, 0] + Stream(motor_rng, 2).take(11) * (limits[:, 1] - limits[:, 0])
    assert np.array_equal(model.q_[:10], expected[:10])
    assert not np.allclose(model.q_[10], expected[10])  # the eleventh is goal babbling's
    explorer.explore(100)
    transfer(pair, model, settings, np.random.default_rng(4), explorer)
    assert explorer.weight_decay_steps == 20.0


def test_forgetting_measures_the_radius_in_joint_ranges():
    """forget_radius is a distance between commands scaled to [0, 1] per joint: on joints of
    range 2, an own command 0.08 rad away (0.04 scaled) retires a transferred one, 0.12 rad
    (0.06) does not. The old test only saw the count fall."""
    from kt.explore import Forgetting, _random_steps_after_transfer

    lower, upper = np.array([0.0, 0.0]), np.array([2.0, 2.0])
    for offset, retired in ((0.08, True), (0.12, False)):
        q_store = np.array([[1.0, 1.0], [1.0 + offset, 1.0]])
        active = np.ones(2, dtype=np.uint8)
        f = Forgetting(q_store[:1], np.array([0]), lower, upper, 0.05)
        _random_steps_after_transfer(q_store, active, 1, 2, lower, upper, np.array([1.0, 1.0]), 1.0,
                                     0.0, 0, f.tree, f.active, f.index, f.radius)
        assert active[0] == (0 if retired else 1), offset


def test_a_model_classs_parameters_and_class_from_python_are_kt_runs(settings_for):
    """From a Python probe: numpy values in model_params hashed through str() (another hash than
    kt-run's lists); a constructor that appends to its list changed the settings; a nested
    class, an int or a module as model_class gave garbled errors or a pickling TypeError."""
    from models_of_our_own import Affine, Outer

    from kt.config import ConfigError, Settings

    lists = Settings(explorer={"model_class": Affine, "model_params": {"ridge": 1.0, "w": [1, 2]}})
    arrays = Settings(explorer={"model_class": Affine, "model_params": {"ridge": np.float32(1.0),
                                                                        "w": np.array([1, 2])}})
    assert arrays.config_hash() == lists.config_hash() and arrays.science() == lists.science()
    settings = Settings(explorer={"model_class": "models_of_our_own.Appends",
                                  "model_params": {"widths": [1, 1]}},
                        schedule={"duration": 60.0, "eval_every": 30.0, "transfer_at": 30.0})
    quiet_run(settings)
    assert settings.explorer.model_params == {"widths": [1, 1]}
    for value, message in ((Outer.Nested, "a nested or local class has no import path"),
                           (3, "it must be an import path"), (np, "it must be an import path")):
        with pytest.raises(ConfigError, match=message):
            Settings(explorer={"model_class": value}).config_hash()
