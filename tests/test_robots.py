"""kt.robots: forward kinematics against the closed form, and PlanarArm's validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kt.robots import GRID_POINTS, PlanarArm, RobotPair, grid_per_joint, load_pair, planar_forward_one

HALF_PI = math.pi / 2
TWO_LINK_LIMITS = [[-HALF_PI, 0.0], [0.4, 2.9]]


def two_link_closed_form(q, l1, l2):
    """x = l1 cos q1 + l2 cos(q1 + q2), y = l1 sin q1 + l2 sin(q1 + q2)."""
    q1, q2 = q[:, 0], q[:, 1]
    return np.stack([l1 * np.cos(q1) + l2 * np.cos(q1 + q2),
                     l1 * np.sin(q1) + l2 * np.sin(q1 + q2)], axis=1)


def three_link_closed_form(q, l1, l2, l3):
    q1, q12, q123 = q[:, 0], q[:, 0] + q[:, 1], q.sum(axis=1)
    return np.stack([l1 * np.cos(q1) + l2 * np.cos(q12) + l3 * np.cos(q123),
                     l1 * np.sin(q1) + l2 * np.sin(q12) + l3 * np.sin(q123)], axis=1)


# ----------------------------------------------------------------------------- known answers
def test_two_link_forward_is_the_closed_form():
    arm = PlanarArm([0.7, 0.4], TWO_LINK_LIMITS)
    q = np.random.default_rng(0).uniform(-math.pi, math.pi, size=(200, 2))
    np.testing.assert_allclose(arm.forward(q), two_link_closed_form(q, 0.7, 0.4), atol=1e-14)


def test_three_link_forward_is_the_closed_form():
    arm = PlanarArm([0.5, 0.25, 0.5], [[-HALF_PI, HALF_PI], [0.0, HALF_PI], [-HALF_PI, HALF_PI]])
    q = np.random.default_rng(1).uniform(-math.pi, math.pi, size=(200, 3))
    np.testing.assert_allclose(arm.forward(q), three_link_closed_form(q, 0.5, 0.25, 0.5),
                               atol=1e-14)


@pytest.mark.parametrize("lengths", [[1.3], [0.7, 0.4], [0.5, 0.25, 0.5], [0.1, 0.2, 0.3, 0.4]])
def test_zero_pose_points_along_x_at_full_reach(lengths):
    arm = PlanarArm(lengths, [[-1.0, 1.0]] * len(lengths))
    np.testing.assert_allclose(arm.forward(np.zeros((1, len(lengths)))), [[sum(lengths), 0.0]],
                               atol=1e-15)
    assert arm.reach == pytest.approx(sum(lengths))


@pytest.mark.parametrize("q, expected", [
    ((HALF_PI, 0.0), (0.0, 1.1)),      # arm straight up
    ((0.0, math.pi), (0.3, 0.0)),      # folded back: l1 - l2
    ((0.0, HALF_PI), (0.7, 0.4)),      # elbow at a right angle
    ((-HALF_PI, HALF_PI), (0.4, -0.7)),
])
def test_two_link_named_poses(q, expected):
    arm = PlanarArm([0.7, 0.4], [[-math.pi, math.pi]] * 2)
    np.testing.assert_allclose(arm.forward(np.array([q])), [expected], atol=1e-15)


def test_compiled_single_step_kinematics_match_the_vectorised_ones():
    arm = PlanarArm([0.4, 0.3, 0.3], [[-HALF_PI, HALF_PI]] * 3)
    q = np.random.default_rng(2).uniform(-math.pi, math.pi, size=(50, 3))
    out = np.empty(2)
    for row, expected in zip(q, arm.forward(q)):
        planar_forward_one(row, arm.lengths_array, out)
        np.testing.assert_allclose(out, expected, atol=1e-14)


# ----------------------------------------------------------------------------- shapes
def test_forward_is_arrays_in_arrays_out():
    arm = PlanarArm([0.7, 0.4], TWO_LINK_LIMITS)
    assert arm.forward(np.zeros((1, 2))).shape == (1, 2)
    assert arm.forward(np.zeros((0, 2))).shape == (0, 2)
    assert arm.forward([[0, 0], [1, 1]]).dtype == np.float64


@pytest.mark.parametrize("q", [np.zeros(2), np.zeros((3, 3)), np.zeros((2, 1)), np.zeros((1, 2, 1))])
def test_forward_rejects_wrong_shapes(q):
    with pytest.raises(ValueError, match=r"q must have shape \(n, 2\)"):
        PlanarArm([0.7, 0.4], TWO_LINK_LIMITS).forward(q)


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize("lengths, limits, message", [
    ([], [], "at least one link"),
    ([0.7, -0.4], TWO_LINK_LIMITS, "positive"),
    ([0.7, 0.0], TWO_LINK_LIMITS, "positive"),
    ([0.7, float("nan")], TWO_LINK_LIMITS, "positive"),
    ([0.7, float("inf")], TWO_LINK_LIMITS, "positive"),
    ([0.7], TWO_LINK_LIMITS, r"one \[lower, upper\] pair per link"),
    ([0.7, 0.4], [[0.0, 1.0]], r"one \[lower, upper\] pair per link"),
    ([0.7, 0.4], [[0.0, -1.0], [0.4, 2.9]], "lower < upper"),
    ([0.7, 0.4], [[1.0, 1.0], [0.4, 2.9]], "lower < upper"),
    ([0.7, 0.4], [[-math.inf, 0.0], [0.4, 2.9]], "lower < upper"),
])
def test_planar_arm_rejects_bad_parameters(lengths, limits, message):
    with pytest.raises(ValueError, match=message):
        PlanarArm(lengths, limits)


def test_planar_arm_is_frozen_hashable_data():
    a = PlanarArm([0.7, 0.4], TWO_LINK_LIMITS)
    b = PlanarArm(np.array([0.7, 0.4]), np.array(TWO_LINK_LIMITS))
    assert a == b and hash(a) == hash(b)  # evaluation caches test points per arm
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.lengths = (1.0, 1.0)
    assert a.n_joints == 2 and a.n_sensory == 2
    np.testing.assert_array_equal(a.limits_array, TWO_LINK_LIMITS)


def test_sampling_clipping_and_grids_respect_the_limits():
    arm = PlanarArm([0.7, 0.4], TWO_LINK_LIMITS)
    limits = np.array(TWO_LINK_LIMITS)
    q = arm.sample_joints(1000, np.random.default_rng(3))
    assert q.shape == (1000, 2)
    assert np.all(q >= limits[:, 0]) and np.all(q <= limits[:, 1])
    np.testing.assert_array_equal(q, arm.sample_joints(1000, np.random.default_rng(3)))
    clipped = arm.clip(np.array([[-10.0, 10.0], [-0.5, 1.0]]))
    np.testing.assert_array_equal(clipped, [[-HALF_PI, 2.9], [-0.5, 1.0]])
    grid = arm.joint_grid(5)
    assert grid.shape == (25, 2)
    np.testing.assert_array_equal(grid.min(axis=0), limits[:, 0])
    np.testing.assert_array_equal(grid.max(axis=0), limits[:, 1])


# ----------------------------------------------------------------------------- robot pairs
def test_the_paper_robot_pairs():
    two = load_pair("two_link")
    assert two.source.lengths == (0.5, 0.5) and two.target.lengths == (0.7, 0.4)
    assert two.source.joint_limits == two.target.joint_limits
    three = load_pair("three_link")
    assert three.source.lengths == (0.4, 0.3, 0.3) and three.target.lengths == (0.5, 0.25, 0.5)


def test_unknown_robot_pair_lists_the_valid_ones():
    with pytest.raises(ValueError, match="unknown robot 'nope'; valid robots: .*three_link, two_link"):
        load_pair("nope")


def test_robot_pair_needs_matching_joint_counts():
    two = PlanarArm([0.7, 0.4], TWO_LINK_LIMITS)
    three = PlanarArm([0.5, 0.25, 0.5], [[-1.0, 1.0]] * 3)
    with pytest.raises(ValueError, match="source has 3 joints, target has 2"):
        RobotPair("mixed", three, two)


# ----------------------------------------------------------------------------- joint grids
@pytest.mark.parametrize("d, per_joint", [(1, 7), (2, 5), (3, 4), (4, 3)])
def test_joint_grid_is_meshgrid_order_with_the_limits_included(d, per_joint):
    arm = PlanarArm([0.3] * d, [[-1.0 - j, 0.5 + j] for j in range(d)])
    axes = [np.linspace(-1.0 - j, 0.5 + j, per_joint) for j in range(d)]
    expected = np.stack([m.reshape(-1) for m in np.meshgrid(*axes, indexing="ij")], axis=1)
    np.testing.assert_array_equal(arm.joint_grid(per_joint), expected)


def test_grid_per_joint_keeps_the_paper_arms_grids_and_caps_many_joints():
    # The paper's arms (two and three joints) keep their grids: their results do not change.
    assert [grid_per_joint(p, d) for p, d in [(300, 2), (400, 2), (64, 3), (80, 3)]] == [300, 400, 64, 80]
    for d in range(4, 14):
        per_joint = grid_per_joint(64, d)
        assert per_joint ** d <= GRID_POINTS < (per_joint + 1) ** d  # the finest grid that fits
    assert grid_per_joint(64, 5) == 18  # 64 per joint would be 2^30 positions (40 GB) for five joints
    assert grid_per_joint(64, 13) == 3  # kt.config.MAX_LINKS: the most joints with 3 values each


def test_the_paper_arms_draw_goals_and_place_test_points_from_their_grids_as_before():
    """The grids of 300 / 64 values per joint (goal region) and 400 / 80 (test points) decide the
    paper runs' goals and test points: pinned here, so a change of either shows."""
    from kt.evaluate import evaluation_points
    from kt.explore import GoalRegion

    for name, goal_grid, test_points in (("two_link", 300, 2206), ("three_link", 64, 7369)):
        arm = load_pair(name).target
        region, explicit = GoalRegion(arm), GoalRegion(arm, per_joint=goal_grid)
        np.testing.assert_array_equal([region.low, region.high], [explicit.low, explicit.high])
        assert len(evaluation_points(arm)) == test_points


def test_a_robot_file_without_a_source_section_is_one_sentence(tmp_path, monkeypatch):
    """It composed (the schema filled in default source arms nobody chose) and then crashed with
    KeyError: 'source' in kt-run and in kt-plot's task-space figure."""
    import importlib.resources

    from kt.config import ConfigError, Settings, _check_robot_file
    from kt.robots import load_pair

    (tmp_path / "robot").mkdir()
    (tmp_path / "robot" / "half.yaml").write_text(
        "name: half\ntarget:\n  lengths: [0.7, 0.4]\n  joint_limits: [[-1.5, 0.0], [0.4, 2.9]]\n")
    real = importlib.resources.files
    monkeypatch.setattr(importlib.resources, "files",
                        lambda package: tmp_path if package == "kt.conf" else real(package))
    with pytest.raises(ValueError, match=r"^conf/robot/half\.yaml gives no source: lengths and "
                                         r"joint_limits \(a robot file gives source: and target:"):
        load_pair("half")
    with pytest.raises(ConfigError, match=r"^robot\.name='half' is not allowed: conf/robot/half\.yaml"):
        _check_robot_file("half")
    _check_robot_file("my_own_arms")  # not a packaged robot: its arms are the config's
    assert Settings().validate().robot.name == "two_link"


def test_each_test_point_is_the_grid_position_nearest_its_cell_centre():
    """The paper's test points are 'evenly spread': one per cell, the grid position nearest the
    cell's centre. Only their count was tested, so the farthest one passed too."""
    from kt.evaluate import evaluation_grid_per_joint, evaluation_points

    arm, spacing = load_pair("two_link").target, 0.05
    points = evaluation_points(arm, spacing)
    positions = arm.forward(arm.joint_grid(evaluation_grid_per_joint(2)))
    cells = np.floor(positions / spacing).astype(np.int64)
    distance = np.linalg.norm(positions - (cells + 0.5) * spacing, axis=1)
    nearest = {}
    for cell, d in zip(map(tuple, cells), distance):
        nearest[cell] = min(d, nearest.get(cell, np.inf))
    point_cells = np.floor(points / spacing).astype(np.int64)
    assert len(points) == len(nearest) and len(set(map(tuple, point_cells))) == len(points)
    got = np.linalg.norm(points - (point_cells + 0.5) * spacing, axis=1)
    assert np.allclose(got, [nearest[tuple(c)] for c in point_cells], rtol=0, atol=1e-15)
