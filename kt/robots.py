"""Planar serial arms with revolute joints.

A robot is data (link lengths in metres, joint limits in radians) plus pure vectorised
kinematics. The sensory space is the end-effector position.

| quantity | shape | unit |
|---|---|---|
| joint angles ``q`` | ``(n, d)`` | rad |
| positions ``x`` | ``(n, 2)`` | m |

Forward kinematics (paper, Section II; METHOD.md):
``x = sum_i l_i [cos(q_1 + .. + q_i), sin(q_1 + .. + q_i)]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from kt.numba_cache import lock_index

lock_index()  # before any kernel is made (kt/numba_cache.py says why)

# The most positions one of kt's joint grids holds (the goal region's and the test points'; about
# 2.1 million, ~100 MB while they pass through the kinematics). The paper's arms stay well below;
# a grid of 64 values per joint would be 10^9 positions (40 GB) for five joints.
GRID_POINTS = 1 << 21


def grid_per_joint(preferred: int, n_joints: int) -> int:
    """``preferred`` values per joint, or fewer (at least 2) so that a grid over ``n_joints``
    joints holds at most ``GRID_POINTS`` positions."""
    per_joint = int(preferred)
    while per_joint > 2 and per_joint ** n_joints > GRID_POINTS:
        per_joint -= 1
    return per_joint


@dataclass(frozen=True)
class PlanarArm:
    """A planar arm: ``lengths`` (d,) metres and ``joint_limits`` (d, 2) radians."""

    lengths: tuple
    joint_limits: tuple

    def __init__(self, lengths, joint_limits):
        lengths = np.asarray(lengths, dtype=float).reshape(-1)
        limits = np.asarray(joint_limits, dtype=float)
        if lengths.size == 0:
            raise ValueError("a PlanarArm needs at least one link length")
        if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
            raise ValueError(f"link lengths must be positive metres, got {lengths.tolist()}")
        if limits.shape != (lengths.size, 2):
            raise ValueError(
                f"joint_limits must hold one [lower, upper] pair per link ({lengths.size}), "
                f"got shape {limits.shape}"
            )
        if not np.all(np.isfinite(limits)) or np.any(limits[:, 0] >= limits[:, 1]):
            raise ValueError(f"each joint limit needs lower < upper, got {limits.tolist()}")
        object.__setattr__(self, "lengths", tuple(lengths.tolist()))
        object.__setattr__(self, "joint_limits", tuple(map(tuple, limits.tolist())))

    @property
    def n_joints(self) -> int:
        """d, the dimension of the motor space."""
        return len(self.lengths)

    @property
    def n_sensory(self) -> int:
        """m, the dimension of the sensory space (2 for a planar arm)."""
        return 2

    @property
    def lengths_array(self) -> np.ndarray:
        return np.asarray(self.lengths, dtype=float)

    @property
    def limits_array(self) -> np.ndarray:
        """(d, 2) array of [lower, upper] joint limits."""
        return np.asarray(self.joint_limits, dtype=float)

    @property
    def reach(self) -> float:
        """Largest distance of the end effector from the base, metres."""
        return float(sum(self.lengths))

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics L(q): (n, d) radians -> (n, 2) metres."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.n_joints:
            raise ValueError(f"q must have shape (n, {self.n_joints}), got {q.shape}")
        angles = np.cumsum(q, axis=1)
        lengths = self.lengths_array
        return np.stack([np.cos(angles) @ lengths, np.sin(angles) @ lengths], axis=1)

    def clip(self, q: np.ndarray) -> np.ndarray:
        """Clip commands to the joint limits."""
        limits = self.limits_array
        return np.clip(q, limits[:, 0], limits[:, 1])

    def sample_joints(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n commands drawn uniformly within the joint limits: (n, d)."""
        limits = self.limits_array
        return rng.uniform(limits[:, 0], limits[:, 1], size=(n, self.n_joints))

    def joint_grid(self, per_joint: int) -> np.ndarray:
        """A regular grid over the joint limits, ``per_joint`` values per joint: (per_joint**d, d),
        the last joint varying fastest (``np.meshgrid(..., indexing="ij")`` order), written
        straight into its array (meshgrid's copies would hold it twice over)."""
        d = self.n_joints
        grid = np.empty((per_joint ** d, d))
        cube = grid.reshape((per_joint,) * d + (d,))  # a view: grid is contiguous
        for j, (lo, hi) in enumerate(self.joint_limits):
            shape = [1] * d
            shape[j] = per_joint
            cube[..., j] = np.linspace(lo, hi, per_joint).reshape(shape)
        return grid


@njit(cache=True, inline="always")
def planar_forward_one(q, lengths, out):
    """Forward kinematics of one command into ``out`` (2,); compiled for the exploration loop."""
    angle = 0.0
    x = 0.0
    y = 0.0
    for i in range(lengths.shape[0]):
        angle += q[i]
        x += lengths[i] * np.cos(angle)
        y += lengths[i] * np.sin(angle)
    out[0] = x
    out[1] = y


@dataclass(frozen=True)
class RobotPair:
    """The source (experienced) and target (new) robot of one experiment."""

    name: str
    source: PlanarArm
    target: PlanarArm

    def __post_init__(self):
        if self.source.n_joints != self.target.n_joints:
            raise ValueError(
                f"robot pair {self.name!r}: source has {self.source.n_joints} joints, target has "
                f"{self.target.n_joints}; kt maps motor spaces one to one (q_s = q_t)"
            )


def config_options(group: str) -> list:
    """The option names of a packaged config group (``conf/GROUP/*.yaml``), sorted."""
    from importlib import resources

    folder = resources.files("kt.conf") / group
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_pair(name: str) -> RobotPair:
    """The robot pair of ``conf/robot/NAME.yaml`` (the same file ``robot=NAME`` composes)."""
    from importlib import resources

    from omegaconf import OmegaConf

    folder = resources.files("kt.conf") / "robot"
    names = config_options("robot")
    if name not in names:
        raise ValueError(f"unknown robot {name!r}; valid robots: {', '.join(names)}")
    path = folder / f"{name}.yaml"
    key = (str(path), Path(str(path)).stat().st_mtime_ns)  # OmegaConf.load takes ~4 ms: once
    if key not in _LOADED:
        _LOADED[key] = _read_pair(name, OmegaConf.to_container(OmegaConf.load(str(path))) or {})
    return _LOADED[key]


_LOADED: dict = {}


def missing_section(data, where: str) -> str | None:
    """One sentence if a robot file's contents lack ``source:`` or ``target:`` (each with
    ``lengths`` and ``joint_limits``); Hydra would fill in the schema's default arms."""
    for side in ("source", "target"):
        section = data.get(side) if isinstance(data, dict) else None
        if not isinstance(section, dict) or not {"lengths", "joint_limits"} <= set(section):
            return (f"{where} gives no {side}: lengths and joint_limits (a robot file gives source: "
                    f"and target:, each with lengths: and joint_limits:, as conf/robot/two_link.yaml does)")
    return None


def _read_pair(name: str, data) -> RobotPair:
    """The pair a robot file's contents give; ValueError naming a missing section."""
    problem = missing_section(data, f"conf/robot/{name}.yaml")
    if problem:
        raise ValueError(problem)
    return RobotPair(
        name=name,
        source=PlanarArm(data["source"]["lengths"], data["source"]["joint_limits"]),
        target=PlanarArm(data["target"]["lengths"], data["target"]["joint_limits"]),
    )
