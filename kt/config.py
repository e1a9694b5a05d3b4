"""Typed settings: the dataclass schemas behind every config group, their range checks, and the
one place that turns a composed Hydra config into objects.

Each bad value raises ``ConfigError`` with one sentence naming the key, the value and what is
allowed. ``register_schemas`` puts the schema in Hydra's ConfigStore as ``kt_schema`` (outside the
user-facing groups), so a wrong type (``transfer.threshold=abc``) fails at composition.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Dict, List, Mapping, Optional, Sequence

from kt.robots import PlanarArm, RobotPair

TRANSFER_METHODS = ("none", "pa", "lpa")
SOURCE_DATA = ("uniform", "babbling", "correspondence")
WEIGHTS = ("distance", "uniform")
GOAL_REGIONS = ("box", "workspace")
FILTERS = ("none", "density")
INVERSE_MODELS = ("knn", "mlp")


MAX_EVALUATIONS = 1_000_000  # rows of one results.csv
MAX_SAMPLES = 100_000_000  # samples one run may store: about 8 GB of model arrays
MAX_K = 1000  # neighbours the inverse model averages; the evaluation keeps k per test point
MAX_NEIGHBOURS = 50_000_000  # test points x explorer.k the evaluation keeps: about 0.8 GB
MAX_LENGTH = 1e4  # metres a link may have: far beyond any arm, short of float overflow in the maps
MAX_ANGLE = 1e4  # radians a joint limit may lie from zero (degrees typed as radians still run, warned)
MAX_NOISE = 1000.0  # explorer.noise in joint ranges (above 1 already warned of): beyond, overflow
MIN_CELL = 1e-6  # metres: the finest goal cell and test-point spacing (1e-300 overflowed a cast)
MAX_RESTARTS = 100  # transfer.n_restarts of LPA's splitting
MAX_WEIGHT = 1e100  # transfer.weight: 1e308 overflowed the weighted mean (NaN errors from the transfer on)
MAX_EPOCHS = 100_000  # transfer.mlp_epochs: passes over every sample at each training (1e6 ran on for minutes)
MAX_LINKS = 13  # the goal region and the test points come from a joint grid of at most
# kt.robots.GRID_POINTS positions: 3 values per joint up to 13 joints, 2 (the limits alone) beyond


class ConfigError(ValueError):
    """A configuration value outside what kt allows."""


def _check(condition: bool, key: str, value: Any, allowed: str) -> None:
    if not condition:
        raise ConfigError(f"{key}={value!r} is not allowed: {allowed}")


def _positive(key: str, value: Any) -> None:
    _check(isinstance(value, (int, float)) and math.isfinite(value) and value > 0, key, value,
           "it must be a positive number")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _integer(key: str, value: Any, low: int, allowed: str) -> None:
    _check(isinstance(value, int) and not isinstance(value, bool) and value >= low, key, value, allowed)


def _normalise(node: Any, key: str = "") -> None:
    """Give every field of a settings dataclass (and those nested in it) the type its schema
    names, as Hydra's composition does: ints and numpy numbers in float fields as floats, numpy
    integers in int fields as ints, arrays and tuples of numbers as lists, a mapping in a nested
    settings field as its dataclass. From Python, ``duration=300`` and ``duration=300.0`` are then
    one configuration, with one config hash and one curve. A value of the wrong kind (a string or
    a bool for a number) is one ConfigError naming its key."""
    import dataclasses
    import numbers
    import typing

    from omegaconf import Container, OmegaConf

    hints = typing.get_type_hints(type(node))
    for f in dataclasses.fields(node):
        name, kind, value = f"{key}{f.name}", hints[f.name], getattr(node, f.name)
        if isinstance(value, Container):  # a piece of a composed config (Settings(robot=cfg.robot))
            value = OmegaConf.to_container(value, resolve=True)
        optional = typing.get_origin(kind) is typing.Union and type(None) in typing.get_args(kind)
        if optional:
            kind = next(a for a in typing.get_args(kind) if a is not type(None))
        if value is None and optional:
            continue
        if f.name in ("model_class", "map_class"):  # the class itself names its import path
            value = _class_path(name, value)
        if f.name in ("model_params", "map_params") and isinstance(value, typing.Mapping):
            value = _plain(value)  # numpy values and tuples as kt-run's composed lists and numbers
        if dataclasses.is_dataclass(kind):
            if isinstance(value, typing.Mapping):
                try:
                    value = kind(**value)
                except TypeError as error:
                    raise ConfigError(f"{name}={dict(value)!r} is not allowed: {error}") from None
            _check(isinstance(value, kind), name, value, f"it must be a {kind.__name__} or a mapping of its keys")
            _normalise(value, f"{name}.")
        elif kind in (float, int):
            real = isinstance(value, numbers.Real) and not isinstance(value, bool)
            _check(real, name, value, f"it must be a{'n integer' if kind is int else ' number'}"
                   + (" or None" if optional else ""))
            if kind is float:
                try:
                    value = float(value) + 0.0  # -0.0 is 0.0: one label, one config hash
                except OverflowError:  # an int beyond any float (10**400)
                    _check(False, name, value, "it must be a finite number")
            elif isinstance(value, numbers.Integral):
                value = int(value)  # a float stays, for the range check to name
        elif typing.get_origin(kind) is list and hasattr(value, "tolist"):
            value = value.tolist()  # a numpy array
        elif typing.get_origin(kind) is list and isinstance(value, tuple):
            value = list(value)
        if typing.get_args(kind) == (float,) and isinstance(value, list):
            value = [float(v) if isinstance(v, numbers.Real) and not isinstance(v, bool) else v for v in value]
        elif f.name == "joint_limits" and isinstance(value, list):
            value = [p.tolist() if hasattr(p, "tolist") else list(p) if isinstance(p, tuple) else p for p in value]
        setattr(node, f.name, value)


def _class_path(key: str, value: Any) -> Any:
    """``explorer.model_class`` / ``transfer.map_class`` as an import path: a class given itself
    becomes ``module.Class``; None and strings stay; anything else is one ConfigError."""
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, type):
        _check("." not in value.__qualname__, key, value, "a nested or local class has no import "
               "path: define it at a module's top level")
        return f"{value.__module__}.{value.__qualname__}"
    _check(False, key, value, "it must be an import path (package.module.Class) or the class itself")


def _check_made(key: str, params: dict, path: str, cls: type, arguments: dict) -> None:
    """Make ``cls(**arguments)`` as a run will; one ConfigError naming ``key`` (the class's
    parameters, ``params``) if its constructor fails."""
    try:
        cls(**arguments)
    except Exception as error:
        name = key.rpartition(".")[2]
        raise ConfigError(f"{key}={dict(params)!r} is not allowed: {path}(**{name}) failed: "
                          f"{type(error).__name__}: {error}") from None


def _plain(value: Any) -> Any:
    """A class's parameters as plain Python: numpy arrays and numbers as lists and numbers,
    tuples as lists, mappings as dicts (they hash and record as kt-run's composed values)."""
    import typing

    if isinstance(value, typing.Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):  # numpy arrays, scalars
        return _plain(value.tolist())
    return value


@dataclass
class ArmConfig:
    lengths: List[float] = field(default_factory=lambda: [0.7, 0.4])
    # List[Any], not List[List[float]]: OmegaConf 2.3 rejects integers inside nested typed lists
    # ("Value -1 (int) is incompatible with type hint 'float'" for [[-1, 0], ...]); validate()
    # checks every pair and stores floats.
    joint_limits: List[Any] = field(default_factory=lambda: [[-1.5707963267948966, 0.0], [0.4, 2.9]])

    def validate(self, key: str) -> None:
        _check(1 <= len(self.lengths) <= MAX_LINKS, f"{key}.lengths", self.lengths,
               f"give 1 to {MAX_LINKS} link lengths (kt draws goals and test points from a grid over "
               f"the joints, too coarse beyond {MAX_LINKS} joints)")
        for i, length in enumerate(self.lengths):
            _positive(f"{key}.lengths[{i}]", length)
            _check(length <= MAX_LENGTH, f"{key}.lengths[{i}]", length,
                   f"a link is at most {MAX_LENGTH:g} m long (lengths are metres)")
        _check(len(self.joint_limits) == len(self.lengths), f"{key}.joint_limits", self.joint_limits,
               f"give one [lower, upper] pair per link: {key}.lengths={list(self.lengths)} has "
               f"{len(self.lengths)} link(s)")
        for i, pair in enumerate(self.joint_limits):
            numbers = isinstance(pair, (list, tuple)) and len(pair) == 2 and all(map(_is_number, pair))
            _check(numbers and pair[0] < pair[1], f"{key}.joint_limits[{i}]", pair,
                   "it must be [lower, upper] radians with lower < upper")
            _check(max(abs(pair[0]), abs(pair[1])) <= MAX_ANGLE, f"{key}.joint_limits[{i}]", pair,
                   f"joint limits are radians, at most {MAX_ANGLE:g} from zero")
        self.joint_limits = [[float(v) for v in pair] for pair in self.joint_limits]

    def arm(self) -> PlanarArm:
        return PlanarArm(self.lengths, self.joint_limits)


@dataclass
class RobotConfig:
    name: str = "two_link"
    source: ArmConfig = field(default_factory=lambda: ArmConfig([0.5, 0.5]))
    target: ArmConfig = field(default_factory=ArmConfig)

    def validate(self) -> None:
        _check(isinstance(self.name, str) and self.name.strip() != "", "robot.name", self.name,
               "it names the robot pair in results.csv and kt-plot: give a non-empty name")
        self.source.validate("robot.source")
        self.target.validate("robot.target")
        _check(len(self.source.lengths) == len(self.target.lengths), "robot.target.lengths",
               self.target.lengths, f"source and target need the same number of joints "
               f"(source has {len(self.source.lengths)}); kt maps motor spaces one to one")

    def pair(self) -> RobotPair:
        return RobotPair(self.name, self.source.arm(), self.target.arm())


@dataclass
class ExplorerConfig:
    name: str = "goal_babbling"
    k: int = 3
    weights: str = "distance"
    noise: float = 0.05
    goal_region: str = "box"
    goal_cell: float = 0.02
    rate: float = 1.0
    motor_babbling: int = 10
    # An inverse model of one's own (README, "An inverse model of one's own"): model_class is its
    # class's import path, model_params its keyword arguments, model_batch the goals it predicts
    # before it learns from their samples; null is kt's nearest-neighbour model (k, weights).
    model_class: Optional[str] = None
    model_params: Dict[str, Any] = field(default_factory=dict)
    model_batch: int = 1

    def samples_by(self, seconds: float) -> int:
        """Samples collected in ``seconds`` of exploration: one every 1/rate s, so
        floor(seconds x rate), with a millionth of a sample's slack for rounded times and
        products like 0.7 x 10."""
        return int(math.floor(seconds * self.rate + 1e-6))

    def validate(self) -> None:
        _check(self.name == "goal_babbling", "explorer.name", self.name,
               "kt's one explorer is goal_babbling (an explorer file of one's own, with an inverse "
               "model of one's own, keeps that name: leave name: out of it)")
        k_allowed = (f"it must be an integer from 1 to {MAX_K} (the model averages the commands of "
                     "k samples; the evaluation keeps k neighbours for every test point)")
        _integer("explorer.k", self.k, 1, k_allowed)
        _check(self.k <= MAX_K, "explorer.k", self.k, k_allowed)
        _check(self.weights in WEIGHTS, "explorer.weights", self.weights, f"valid: {', '.join(WEIGHTS)}")
        _check(math.isfinite(self.noise) and 0 <= self.noise <= MAX_NOISE, "explorer.noise", self.noise,
               "it must be a fraction of the joint range >= 0 and at most 1000")
        _check(self.goal_region in GOAL_REGIONS, "explorer.goal_region", self.goal_region,
               f"valid: {', '.join(GOAL_REGIONS)}")
        _positive("explorer.goal_cell", self.goal_cell)
        _check(self.goal_cell >= MIN_CELL, "explorer.goal_cell", self.goal_cell,
               f"a goal cell is at least {MIN_CELL:g} m (a micrometre) wide")
        _positive("explorer.rate", self.rate)
        _integer("explorer.motor_babbling", self.motor_babbling, 1,
                 "it must be an integer >= 1 (an empty model needs a first random command)")
        _integer("explorer.model_batch", self.model_batch, 1,
                 "it must be an integer >= 1 (goals predicted before the model learns from them)")
        _check(isinstance(self.model_params, Mapping), "explorer.model_params", self.model_params,
               "it must be a mapping of keyword arguments ({} for none)")
        if self.model_class is not None:  # without one, model_params are warned of (_no_effect):
            # a sweep over explorer.model_class=null,mymodels.Mine shares them with kt's model
            self._model_class()  # its parameters: check_model_params, which knows the robot

    def check_model_params(self, arm: PlanarArm) -> None:
        """Make the inverse model of one's own with its parameters, as a run will: a
        constructor's error now, not after the exploration before it."""
        if self.model_class is None:
            return
        cls = self._model_class()
        _check_made("explorer.model_params", self.model_params, self.model_class, cls,
                    self.model_arguments(cls, arm, random_state=0))

    def model_arguments(self, cls: type, arm: PlanarArm, random_state: int) -> dict:
        """``model_params``, plus ``joint_limits`` (a list of [lower, upper] radians), ``reach``
        (metres) and ``random_state`` where the class's constructor names them."""
        from kt.plugins import class_arguments

        return class_arguments(cls, self.model_params, joint_limits=arm.limits_array.tolist(),
                               reach=arm.reach, random_state=random_state)

    def _model_class(self) -> type:
        """The class explorer.model_class names (imported; ConfigError if it cannot be)."""
        from kt.plugins import import_class

        self.model_class = _class_path("explorer.model_class", self.model_class)
        try:
            return import_class(self.model_class, ("predict(x)", "partial_fit(q, x)"),
                                "the inverse model class")
        except ValueError as error:
            raise ConfigError(f"explorer.model_class={self.model_class!r} is not allowed: {error}") from None


@dataclass
class TransferConfig:
    method: str = "lpa"
    threshold: Optional[float] = None
    n_source: Optional[int] = None
    # As the transfer YAMLs say, so Settings() in Python runs what kt-run runs; none.yaml keeps
    # uniform (it has no effect there), the value its jobs' config hashes were made with.
    source_data: str = "correspondence"
    source_spread: float = 0.05
    c_min: float = 0.001
    n_min: Optional[int] = None
    max_components: int = 50
    n_restarts: int = 3
    reg_covar: float = 1e-6
    # Beyond the paper (issue 7): ways to live with inaccurate transferred data.
    weight: float = 1.0
    weight_decay: Optional[float] = None
    forget_radius: Optional[float] = None
    filter: str = "none"
    filter_quantile: float = 0.05
    inverse_model: str = "knn"
    mlp_epochs: int = 5
    # A domain map of one's own (README, "A transfer map of your own"): transfer.method names it,
    # map_class is its class's import path, map_params its keyword arguments.
    map_class: Optional[str] = None
    map_params: Dict[str, Any] = field(default_factory=dict)

    def validate(self) -> None:
        if self.method == "none":
            pass  # a sweep's scratch job may carry its map's options: warned of, unused
        elif self.map_class is None:
            _check(self.method in TRANSFER_METHODS, "transfer.method", self.method,
                   f"valid transfer methods: {', '.join(TRANSFER_METHODS)} (or a name of your own "
                   f"with transfer.map_class)")
            _check(not self.map_params, "transfer.map_params", self.map_params,
                   "they are the keyword arguments of transfer.map_class, which is not set")
        else:
            _check(self.method not in TRANSFER_METHODS, "transfer.method", self.method,
                   f"with transfer.map_class={self.map_class} give the method a name of its own "
                   f"(not {', '.join(TRANSFER_METHODS)}, which are kt's)")
            _check(isinstance(self.method, str) and self.method.strip() != "" and "@" not in self.method
                   and " " not in self.method, "transfer.method", self.method,
                   "a method's name is one word (it begins its runs' labels: NAME@180)")
            self._map_class()  # its parameters: check_map_params, which knows the robot
        if self.threshold is not None:
            _positive("transfer.threshold", self.threshold)
        if self.n_source is not None:
            _integer("transfer.n_source", self.n_source, 1, "it must be an integer >= 1 or null (as many as a scratch run collects)")
        _check(self.source_data in SOURCE_DATA, "transfer.source_data", self.source_data,
               f"valid: {', '.join(SOURCE_DATA)}")
        _check(math.isfinite(self.source_spread) and self.source_spread >= 0, "transfer.source_spread",
               self.source_spread, "it must be a fraction of the joint range >= 0")
        _positive("transfer.c_min", self.c_min)
        if self.n_min is not None:
            _integer("transfer.n_min", self.n_min, 2, "it must be an integer >= 2 or null (D + 1)")
        _integer("transfer.max_components", self.max_components, 1, "it must be an integer >= 1")
        _integer("transfer.n_restarts", self.n_restarts, 1, f"it must be an integer from 1 to {MAX_RESTARTS}")
        _check(self.n_restarts <= MAX_RESTARTS, "transfer.n_restarts", self.n_restarts,
               f"it must be an integer from 1 to {MAX_RESTARTS} (each restart fits the splitting "
               "again: 100000 ran for minutes)")
        _positive("transfer.reg_covar", self.reg_covar)
        _positive("transfer.weight", self.weight)
        _check(self.weight <= MAX_WEIGHT, "transfer.weight", self.weight,
               f"it must be a positive number of at most {MAX_WEIGHT:g} (the transferred samples' "
               "weight beside one's own, 1; near 1e308 the weighted mean overflows)")
        if self.weight_decay is not None:
            _positive("transfer.weight_decay", self.weight_decay)
        if self.forget_radius is not None:
            _positive("transfer.forget_radius", self.forget_radius)
        _check(self.filter in FILTERS, "transfer.filter", self.filter, f"valid: {', '.join(FILTERS)}")
        # Under transfer=none the filter does nothing, and ineffective_options says so.
        density = self.method in ("lpa", "none") or (
            self.map_class is not None and callable(getattr(self._map_class(), "log_density", None)))
        _check(self.filter == "none" or density, "transfer.filter", self.filter,
               "the density filter needs transfer=lpa (it uses LPA's mixture model), or a map "
               "class of one's own with log_density(z)")
        _check(self.inverse_model in INVERSE_MODELS, "transfer.inverse_model", self.inverse_model,
               f"valid: {', '.join(INVERSE_MODELS)}")
        _integer("transfer.mlp_epochs", self.mlp_epochs, 1, f"it must be an integer from 1 to {MAX_EPOCHS}")
        _check(self.mlp_epochs <= MAX_EPOCHS, "transfer.mlp_epochs", self.mlp_epochs,
               f"it must be an integer from 1 to {MAX_EPOCHS} (each epoch passes over every sample)")
        _check(0 <= self.filter_quantile < 1, "transfer.filter_quantile", self.filter_quantile,
               "it must be a fraction in [0, 1)")

    def check_map_params(self, motor_dims: int) -> None:
        """Make the map class of one's own with its parameters, as the transfer will (with the
        robot's ``motor_dims``): a constructor's error now, not after the exploration before it."""
        if self.method == "none" or self.map_class is None:
            return
        cls = self._map_class()
        _check_made("transfer.map_params", self.map_params, self.map_class, cls,
                    map_arguments(cls, self.map_params, motor_dims, random_state=0))

    def _map_class(self) -> type:
        """The class transfer.map_class names (imported; ConfigError if it cannot be)."""
        from kt.transfer import map_class

        self.map_class = _class_path("transfer.map_class", self.map_class)
        try:
            return map_class(self.method, self.map_class)
        except ValueError as error:
            raise ConfigError(f"transfer.map_class={self.map_class!r} is not allowed: {error}") from None


@dataclass
class ScheduleConfig:
    duration: float = 1000.0
    eval_every: float = 60.0
    transfer_at: float = 180.0

    def validate(self, transfer: TransferConfig) -> None:
        _positive("schedule.duration", self.duration)
        _positive("schedule.eval_every", self.eval_every)
        evaluations = self.duration / self.eval_every
        if evaluations > MAX_EVALUATIONS:  # either key may be the mistake: both named
            many = f"{evaluations:,.0f}" if evaluations < 1e12 else f"{evaluations:.3g}"
            raise ConfigError(f"schedule.duration={self.duration:g} with schedule.eval_every="
                              f"{self.eval_every:g} is not allowed: a run evaluates at most "
                              f"{MAX_EVALUATIONS:,} times (duration / eval_every), and this is {many}")
        if transfer.method != "none":
            _check(math.isfinite(self.transfer_at) and 0 < self.transfer_at <= self.duration,
                   "schedule.transfer_at", self.transfer_at,
                   f"the transfer time must lie inside the run, 0 < transfer_at <= schedule.duration ({self.duration:g})")

    def evaluation_times(self) -> List[float]:
        """Every multiple of eval_every from 0 through duration, and duration itself.

        Multiples are rounded to the nanosecond: ``3 * 0.7`` is 2.0999999999999996, which would
        print as such and, with ``transfer_at=2.1``, evaluate the model before the transfer; the
        last multiple within a nanosecond of the duration is the duration."""
        count = int(math.floor(self.duration / self.eval_every + 1e-9))
        times = [round(i * self.eval_every, 9) for i in range(count + 1)]
        if self.duration - times[-1] > 1e-9:
            times.append(self.duration)
        else:
            times[-1] = self.duration
        return times


@dataclass
class EvaluationConfig:
    spacing: float = 0.02
    tolerance: float = 0.01

    def validate(self) -> None:
        _positive("evaluation.spacing", self.spacing)
        _check(self.spacing >= MIN_CELL, "evaluation.spacing", self.spacing,
               f"test-point cells are at least {MIN_CELL:g} m (a micrometre) wide")
        _positive("evaluation.tolerance", self.tolerance)


@dataclass
class Settings:
    """Everything one run needs. Built from the composed config by ``settings_from_config``."""

    robot: RobotConfig = field(default_factory=RobotConfig)
    explorer: ExplorerConfig = field(default_factory=ExplorerConfig)
    transfer: TransferConfig = field(default_factory=TransferConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    seed: int = 0
    label: Optional[str] = None
    experiment: str = "custom"
    condition: Optional[str] = None
    conditions: Dict[str, Any] = field(default_factory=dict)

    def validate(self) -> "Settings":
        _normalise(self)
        _check(isinstance(self.seed, int) and 0 <= self.seed < 2**63, "seed", self.seed,
               "it must be an integer from 0 to 2**63 - 1 (results.csv and kt-plot keep it as a "
               "64-bit integer)")
        _check(self.label is None or (isinstance(self.label, str) and self.label == self.label.strip()),
               "label", self.label, "a label is a name without spaces at its ends (kt-plot reads "
               "'scratch ' as scratch), or null (or '') for the derived one")
        _check(self.label != "scratch" or self.transfer.method == "none", "label", self.label,
               f"scratch names the runs without transfer, the reference kt-plot compares every "
               f"transfer with, and this run has transfer={self.transfer.method}")
        self.robot.validate()
        self.explorer.validate()
        self.transfer.validate()
        self.transfer.check_map_params(len(self.robot.target.lengths))
        self.explorer.check_model_params(self.robot.target.arm())
        _check(self.explorer.model_class is None or self.transfer.inverse_model == "knn"
               or self.transfer.method == "none", "transfer.inverse_model", self.transfer.inverse_model,
               f"with explorer.model_class={self.explorer.model_class} the run's inverse model is "
               "that class from the start; transfer.inverse_model=mlp would replace it at the "
               "transfer (use one or the other)")
        self.schedule.validate(self.transfer)
        self.evaluation.validate()
        samples = self.schedule.duration * self.explorer.rate
        _check(samples <= MAX_SAMPLES, "schedule.duration", self.schedule.duration,
               f"a run may store at most {MAX_SAMPLES:,} samples (about 8 GB), and "
               f"{self.schedule.duration:g} s x explorer.rate {self.explorer.rate:g}/s is {samples:,.0f}")
        self._check_evaluation_size()
        if self.transfer.method != "none" and self.transfer.n_source is not None:
            _check(samples + self.transfer.n_source <= MAX_SAMPLES, "transfer.n_source", self.transfer.n_source,
                   f"a run may store at most {MAX_SAMPLES:,} samples (about 8 GB), its own "
                   f"{samples:,.0f} and the transferred ones together")
        if self.transfer.method != "none":
            own = self.explorer.samples_by(self.schedule.transfer_at)
            needed = 2 * len(self.robot.target.lengths) + 3
            _check(own >= needed, "schedule.transfer_at", self.schedule.transfer_at,
                   f"transfer needs at least {needed} correspondences, and {self.schedule.transfer_at:g} s "
                   f"x explorer.rate {self.explorer.rate:g}/s gives {own}")
        return self

    def _check_evaluation_size(self) -> None:
        """The evaluation keeps k neighbours (16 bytes each) for every test point: a fine
        ``evaluation.spacing`` with a large ``explorer.k`` would die allocating gigabytes."""
        from kt.evaluate import evaluation_grid_positions, evaluation_points

        k, joints = self.explorer.k, len(self.robot.target.lengths)
        if k * evaluation_grid_positions(joints) <= MAX_NEIGHBOURS:
            return  # no spacing gives more test points than the joint grid has positions
        n = len(evaluation_points(self.robot.pair().target, self.evaluation.spacing))
        _check(n * k <= MAX_NEIGHBOURS, "evaluation.spacing", self.evaluation.spacing,
               f"the evaluation keeps explorer.k={k} neighbours for each of its {n:,} test points, "
               f"{n * k:,} in all, and at most {MAX_NEIGHBOURS:,} (about 0.8 GB) are allowed: use a "
               "larger evaluation.spacing or a smaller explorer.k")

    @property
    def run_label(self) -> str:
        """The curve's name: ``scratch``, ``lpa@180``, ``lpa@900 thr=0.005`` (or ``label``)."""
        if self.label:
            return self.label
        if self.transfer.method == "none":
            return "scratch"
        label = f"{self.transfer.method}@{self.schedule.transfer_at:g}"
        t = self.transfer
        if t.threshold is not None:
            label += f" thr={t.threshold:g}"
        if t.filter == "density":
            label += f" density={t.filter_quantile:g}"
        # The remedies below act on kt's nearest-neighbour model (an MLP or a model of one's own
        # replaces it: _no_effect).
        knn = t.inverse_model == "knn" and self.explorer.model_class is None
        if knn and t.weight != 1.0:
            label += f" w={t.weight:g}"
        if knn and t.weight_decay is not None:
            label += f" tau={t.weight_decay:g}"
        if knn and t.forget_radius is not None:
            label += f" forget={t.forget_radius:g}"
        if t.inverse_model != "knn":
            label += f" {t.inverse_model}"
        return label

    def _no_effect(self) -> list[tuple[list[str], str]]:
        """The options that do nothing in this configuration: ``(dotted keys, sentence)`` groups,
        the sentence a template of ``{options}`` (the changed ones) and ``{verb}`` (has/have)."""
        t, e = self.transfer, self.explorer
        groups = []
        with_ = "{options} {verb} no effect with "  # the sentence of most groups begins so
        if t.method == "none":  # every transfer option and the time (science() leaves them out)
            groups.append(([f"transfer.{f.name}" for f in fields(TransferConfig) if f.name != "method"]
                           + ["schedule.transfer_at"],
                           "transfer=none transfers nothing, so {options} {verb} no effect"))
        else:
            if t.method != "lpa":
                groups.append(([f"transfer.{name}" for name in ("c_min", "n_min", "max_components",
                                                                "n_restarts", "reg_covar")],
                               with_ + ("transfer=pa (they are LPA's options; PA fits one map)"
                                        if t.method == "pa" else f"transfer.method={t.method} (they "
                                        "are LPA's options; a map of one's own takes transfer.map_params)")))
            if t.filter != "density":
                groups.append((["transfer.filter_quantile"], with_ + f"transfer.filter={t.filter} (it "
                               "is the density filter's)"))
            if t.source_data != "correspondence":
                groups.append((["transfer.source_spread"], with_ + f"transfer.source_data={t.source_data} "
                               "(it spreads the source data around the correspondences)"))
            if t.inverse_model != "mlp":
                groups.append((["transfer.mlp_epochs"], with_ + f"transfer.inverse_model={t.inverse_model}"))
            else:
                groups.append(([f"transfer.{name}" for name in ("weight", "weight_decay", "forget_radius")],
                               with_ + "transfer.inverse_model=mlp (they act on the nearest-neighbour "
                               "model, which the MLP replaces from the transfer on)"))
            if e.model_class is not None:
                groups.append(([f"transfer.{name}" for name in ("weight", "weight_decay", "forget_radius")],
                               with_ + f"explorer.model_class={e.model_class} (they act on kt's "
                               "nearest-neighbour model, which that class replaces)"))
        if e.model_class is None:
            groups.append((["explorer.model_batch", "explorer.model_params"], with_ + "kt's "
                           "nearest-neighbour model (for a model of one's own, explorer.model_class)"))
        else:
            groups.append((["explorer.k", "explorer.weights"], with_ + f"explorer.model_class="
                           f"{e.model_class} (they are kt's nearest-neighbour model's; a model of "
                           "one's own takes explorer.model_params)"))
        if e.goal_region != "workspace":
            groups.append((["explorer.goal_cell"], with_ + f"explorer.goal_region={e.goal_region} (it "
                           "is the workspace raster's cell)"))
        return groups

    def ineffective_options(self) -> list[str]:
        """One sentence per group of options set away from their defaults where they do nothing
        (a sweep's scratch job with the threshold of its transfer jobs; LPA's options under PA),
        and for motor babbling that fills the whole run. kt-run logs them as warnings."""
        defaults = _packaged_values()
        current = {**{f"transfer.{k}": v for k, v in asdict(self.transfer).items()},
                   **{f"explorer.{k}": v for k, v in asdict(self.explorer).items()},
                   "schedule.transfer_at": self.schedule.transfer_at}
        said = []
        for keys, sentence in self._no_effect():
            changed = [f"{key}={current[key]!r}" for key in keys if current[key] not in defaults[key]]
            if changed:
                said.append(sentence.format(options=", ".join(changed),
                                            verb="has" if len(changed) == 1 else "have"))
        samples = self.explorer.samples_by(self.schedule.duration)
        e = self.explorer
        steps = samples - e.motor_babbling  # goal-babbling steps
        if e.model_class is not None and e.model_batch > steps > 0:
            said.append(f"explorer.model_batch={e.model_batch} is more than the run's {steps} "
                        f"goal-babbling steps: {e.model_class} never learns from its own "
                        f"goal-babbling samples, only from the {e.motor_babbling} motor-babbling "
                        "ones (and any transferred)")
        if self.explorer.motor_babbling >= samples:
            said.append(f"explorer.motor_babbling={self.explorer.motor_babbling} covers the whole run "
                        f"({samples} samples): every command is random, none comes from goal babbling")
        return said

    def science(self) -> dict:
        """The settings that decide a run's curve, flat (``{"explorer.k": 3, ...}``): all but the
        seed, the names (label, experiment, condition) and the options that do nothing here
        (``_no_effect``; a run without transfer has no transfer options, transfer time or
        source robot). results.json records them; kt-plot keeps runs
        of one label apart when they differ."""
        _normalise(self)
        data = asdict(self)
        for key in ("conditions", "seed", "label", "experiment", "condition"):
            data.pop(key)
        _drop_unset_map(data["transfer"])
        _drop_unset_model(data["explorer"])
        if self.transfer.method == "none":  # nothing is transferred: the source and when, unused
            data["transfer"] = {"method": "none"}
            data["schedule"].pop("transfer_at")
            data["robot"].pop("source")
        flat = _flatten(data)
        for keys, _ in self._no_effect():
            for key in keys:  # a mapping's keys too (explorer.model_params.NAME)
                for recorded in [k for k in flat if k == key or k.startswith(key + ".")]:
                    flat.pop(recorded)
        return flat

    def config_hash(self) -> str:
        """A stable hash of everything that decides the results (not the label alone)."""
        _normalise(self)  # 300 and 300.0 hash alike, as kt-run's composed floats
        data = asdict(self)
        data.pop("conditions")
        _drop_unset_map(data["transfer"])  # as before these keys existed: resume keeps working
        _drop_unset_model(data["explorer"])
        # Every key as composed, even those without effect: a preset's scratch condition is
        # composed on transfer=lpa (source_data=correspondence) and transfer=none on none.yaml
        # (uniform), and both hashes are in existing sweep folders (tests/test_config.py pins them).
        text = json.dumps(data, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def map_arguments(cls: type, map_params: dict, motor_dims: int, random_state: int) -> dict:
    """A map class's keyword arguments: ``map_params``, plus ``motor_dims`` (the number of joints)
    and ``random_state`` (drawn per run, as LPA's) where its constructor takes them and
    ``map_params`` does not set them."""
    from kt.plugins import class_arguments

    return class_arguments(cls, map_params, motor_dims=motor_dims, random_state=random_state)


def _drop_unset_map(transfer: dict) -> None:
    """Leave out map_class and map_params where no map of one's own is set."""
    if transfer.get("map_class") is None and not transfer.get("map_params"):
        transfer.pop("map_class", None)
        transfer.pop("map_params", None)


def _drop_unset_model(explorer: dict) -> None:
    """Leave out model_class, model_params and model_batch where no inverse model of one's own
    is set and they keep their defaults: configurations hash as before these keys existed."""
    if (explorer.get("model_class") is None and not explorer.get("model_params")
            and explorer.get("model_batch") == 1):
        for key in ("model_class", "model_params", "model_batch"):
            explorer.pop(key, None)


def _flatten(data: dict, prefix: str = "") -> dict:
    """Nested dicts as one ``{"dotted.key": value}`` dict (lists are values)."""
    flat = {}
    for key, value in data.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def register_schemas() -> None:
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="kt_schema", node=Settings)


@functools.lru_cache(maxsize=None)
def _packaged_values() -> dict:
    """``{dotted key: values}`` of the transfer and explorer options and the transfer time: the
    schema's default and every value a packaged transfer, explorer or schedule config, or a
    preset's top level, gives. A value
    among them is not the user's doing (a preset's scratch job holds lpa.yaml's source_data)."""
    from importlib.resources import files

    from omegaconf import OmegaConf

    values = {**{f"transfer.{k}": [v] for k, v in asdict(TransferConfig()).items()},
              **{f"explorer.{k}": [v] for k, v in asdict(ExplorerConfig()).items()},
              "schedule.transfer_at": [ScheduleConfig().transfer_at]}
    conf = files("kt.conf")
    for path in conf.joinpath("schedule").iterdir():  # each robot's own transfer time
        if path.name.endswith(".yaml"):
            values["schedule.transfer_at"].append(OmegaConf.load(str(path)).get("transfer_at"))
    for group in ("transfer", "explorer", "experiment"):
        for path in conf.joinpath(group).iterdir():
            if not path.name.endswith(".yaml"):
                continue
            data = OmegaConf.to_container(OmegaConf.load(str(path)))
            sections = {group: data} if group != "experiment" else data
            for section in ("transfer", "explorer"):
                for key, value in ((sections or {}).get(section) or {}).items():
                    if f"{section}.{key}" in values:
                        values[f"{section}.{key}"].append(value)
    return values


def settings_from_config(cfg, overrides: Sequence[str] = ()) -> Settings:
    """Composed config (DictConfig) -> validated ``Settings``; applies ``condition`` if set.

    ``overrides`` are the command line's (Hydra's task overrides): one that changes a key the
    condition sets is refused, since the condition would silently win over it.
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        if cfg.get("condition") is not None:
            conditions = cfg.get("conditions") or {}
            name = str(cfg.condition)
            if name not in conditions:
                valid = ", ".join(map(str, conditions)) or "none are defined (use an experiment preset)"
                raise ConfigError(f"condition={name!r} is not allowed: valid conditions: {valid}")
            _check_condition_overrides(cfg, name, OmegaConf.to_container(conditions[name]), overrides)
            cfg = OmegaConf.merge(cfg, conditions[name])
        settings = OmegaConf.to_object(cfg)
    except OmegaConfBaseException as error:
        message = str(error).splitlines()[0]
        key = getattr(error, "full_key", None)
        raise ConfigError(f"{key}: {message}" if key else message) from None
    if not isinstance(settings, Settings):
        settings = Settings(**settings)
    _check_robot_file(settings.robot.name)
    return settings.validate()


def _check_robot_file(name: str) -> None:
    """A packaged robot file without a ``source:`` (or ``target:``) section composes: the schema
    fills in its default arms, which nobody chose. Say so instead."""
    from kt.robots import config_options, load_pair

    if name in config_options("robot"):
        try:
            load_pair(name)
        except ValueError as error:
            raise ConfigError(f"robot.name={name!r} is not allowed: {error}") from None


_GROUPS = ("robot", "explorer", "transfer", "schedule")  # the config groups a condition can touch
_GROUP_IDENTITY = {"transfer": "transfer.method", "robot": "robot.name", "explorer": "explorer.name"}


def _check_condition_overrides(cfg, name: str, condition: dict, overrides: Sequence[str]) -> None:
    """Refuse an override that changes a key condition ``name`` sets (``schedule.transfer_at=100``
    with ``condition=lpa@180``, ``transfer=pa`` with it): the run would be the condition's. A
    group option conflicts only through what it names (a transfer's method, a robot's name)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    fixed = _flatten(condition)
    for override in OverridesParser.create().parse_overrides(list(overrides)):
        key = override.key_or_group
        # A group option (transfer=pa) names its method; its other keys are the option's defaults,
        # which a condition may set (schedule=three_link keeps the condition's transfer time).
        named = [_GROUP_IDENTITY[key]] if key in _GROUP_IDENTITY else [] if key in _GROUPS else None
        for dotted, value in fixed.items():
            matches = dotted in named if named is not None else dotted == key or dotted.startswith(key + ".")
            if matches and OmegaConf.select(cfg, dotted) != value:
                raise ConfigError(
                    f"{override.input_line} is not allowed with condition={name} of "
                    f"experiment={cfg.get('experiment')}, which sets {dotted}={value!r}: a "
                    "condition's own keys cannot be overridden (leave the override out, or run "
                    "without the preset)")


def preset_settings(experiment: str) -> dict:
    """``{run label: Settings.science()}`` of every condition of the packaged preset
    ``experiment``, as kt-run records them; ``{}`` if it is no packaged preset (or does not
    compose). kt-plot tells the preset's own runs from variants of them with it."""
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return {}  # inside a Hydra app or another composition: leave it alone (and uncached)
    return _preset_settings(experiment)


@functools.lru_cache(maxsize=None)
def _preset_settings(experiment: str) -> dict:
    import warnings

    from hydra import compose, initialize_config_module

    try:
        register_schemas()
        with initialize_config_module(config_module="kt.conf", version_base="1.3"), \
                warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cfg = compose(config_name="config", overrides=[f"experiment={experiment}"])
        found = {}
        for name in cfg.get("conditions") or {}:
            chosen = cfg.copy()
            chosen.condition = name
            settings = settings_from_config(chosen)
            found[settings.run_label] = settings.science()
        return found
    except Exception:  # noqa: BLE001 - an unknown or broken preset has no reference settings
        return {}
