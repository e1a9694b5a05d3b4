"""One run of the paper's protocol: ``run(settings) -> rows``. No Hydra, no files.

The schedule: goal babbling of the target from an empty model for ``schedule.duration`` seconds
(``explorer.rate`` samples per second), an evaluation every ``schedule.eval_every`` seconds, and,
unless ``transfer.method`` is ``none``, guided exploration and transfer (Algorithm 1) at
``schedule.transfer_at``: the target's own samples so far are replayed on the source, a domain map
is learned from the pairs, source data mapped through it is inserted into the target's model, and
the target goes on babbling. An evaluation at the transfer time sees the model after the transfer;
its row also holds the same evaluation of the model just before the transfer
(``reaching_rate_before_transfer``, ``mean_error_before_transfer``), the step the curve takes there.

Random streams: one ``SeedSequence(seed)`` spawns the explorer's streams and the transfer's, so a
transfer run and its scratch twin see the same exploration noise and goals.
"""

from __future__ import annotations

import copy
import hashlib
import logging
import threading
import time as _time
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from kt.config import ConfigError, Settings, map_arguments
from kt.evaluate import Evaluator, evaluation_grid_positions, evaluation_points, reaching_rate
from kt.explore import Forgetting, GoalBabbling, gap_fraction, reachable_positions, workspace_cells
from kt.models import TRANSFERRED, MLPInverse, NearestNeighbourInverse, OwnInverse
from kt.plugins import failure
from kt.robots import RobotPair
from kt.threads import threads_problem
from kt.transfer import make_map, map_class, transfer_accuracy

log = logging.getLogger("kt")
FEW_TEST_POINTS = 100  # fewer make the reaching rate coarse: a run warns
WIDE_NOISE = 1.0  # explorer.noise above one joint range (a standard deviation): a run warns


@dataclass
class TransferOutcome:
    """What a transfer put into the target's model, and how good it was."""

    n_source: int
    n_kept: int
    accuracy: float  # fraction of transferred points within the tolerance of the truth (before filtering)
    n_components: int

    @property
    def reuse_fraction(self) -> float:
        return self.n_kept / self.n_source


def own_inverse_model(cfg, arm, rng: np.random.Generator) -> OwnInverse:
    """The inverse model of one's own that ``explorer.model_class`` names, made for ``arm`` with
    ``explorer.model_params`` (and a ``random_state`` drawn from ``rng`` if it takes one)."""
    cls = cfg._model_class()
    seed = int(rng.integers(2**31 - 1))
    return OwnInverse(cls(**cfg.model_arguments(cls, arm, random_state=seed)), cfg.model_class,
                      arm.n_joints)


def _global_random_states():
    """numpy's and Python's global generator states, to tell whether a run drew from them."""
    import random

    state = np.random.get_state()
    return state[1].tobytes(), state[2], random.getstate()


def source_data(pair: RobotPair, settings: Settings, correspondences_q: np.ndarray,
                rng: np.random.Generator) -> np.ndarray:
    """Commands (n, d) of the source experience ``xi_s`` to transfer.

    ``uniform``: uniform within the source's joint limits. ``babbling``: the source's own goal
    babbling for n steps (its experience, explored the way the target explores). ``correspondence``:
    resampled around the correspondences' commands (a Gaussian of ``source_spread`` x joint range),
    where the map was learned.
    """
    n = settings.transfer.n_source or settings.explorer.samples_by(settings.schedule.duration)
    source = pair.source
    if settings.transfer.source_data == "uniform":
        return source.sample_joints(n, rng)
    if settings.transfer.source_data == "babbling":
        cfg = settings.explorer
        model = NearestNeighbourInverse(k=cfg.k, weights=cfg.weights)
        learner = own_inverse_model(cfg, source, rng) if cfg.model_class else None
        GoalBabbling.create(source, model, rng, noise=cfg.noise, goal_region=cfg.goal_region,
                            goal_cell=cfg.goal_cell, motor_babbling=cfg.motor_babbling,
                            learner=learner, learner_batch=cfg.model_batch).explore(n)
        return model.samples()[0]
    limits = source.limits_array
    picks = rng.integers(0, correspondences_q.shape[0], size=n)
    sigma = settings.transfer.source_spread * (limits[:, 1] - limits[:, 0])
    return source.clip(correspondences_q[picks] + rng.standard_normal((n, source.n_joints)) * sigma)


@dataclass
class MappedSource:
    """Algorithm 1's mapping step: the learned map f, the correspondences it was fitted on (the
    source's replays of the target's commands), and the source data mapped into the target."""

    domain_map: object
    z_source: np.ndarray  # (n, d + 2): the target's commands and the source's positions for them
    q_s: np.ndarray  # the source data's commands
    q_hat: np.ndarray  # mapped commands, clipped to the target's joint limits
    x_hat: np.ndarray  # mapped positions
    errors: np.ndarray  # |FK_target(q_hat) - x_hat|, metres (ground truth, for evaluation)


_FITS: OrderedDict = OrderedDict()  # fit_domain_map's memo: key -> (fitted map, warnings)
_FITS_LOCK = threading.Lock()
# Least recently used goes first. A sweep that runs its seeds for one condition, then for the
# next, hits only if every seed's fit is still held: room for 128 (a three-link LPA map pickles
# to about 50 KB).
FIT_MEMO_SIZE = 128


def fit_domain_map(method: str, params: dict, z_source: np.ndarray, z_target: np.ndarray,
                   map_class: str | None = None):
    """``make_map(method, map_class, **params).fit(z_source, z_target)`` and the warnings the fit
    gave, memoised in this process.

    Why: the fit is deterministic (its seed is in ``params``) and sweeps repeat it. Conditions
    that differ only after the fit (a threshold, a filter, a weight, forgetting) replay the same
    samples for the same seed and transfer time: the 60 LPA jobs of ``experiment=fig5`` hold 10
    distinct fits, those of ``negative_transfer`` 90 and 10, and a process runs many jobs
    (``make reproduce`` all of a preset's, the joblib launcher many per worker). The key is the exact bytes of both inputs and the parameters
    (plain values only; anything else is fitted afresh), so a hit is the fit a fresh call would
    make; each caller gets its own copy.
    """
    # The fit sees the very arrays the key hashes (a Fortran-ordered copy of the same numbers
    # can fit differently in the last bits).
    z_source = np.ascontiguousarray(z_source, dtype=np.float64)
    z_target = np.ascontiguousarray(z_target, dtype=np.float64)
    plain = all(v is None or isinstance(v, (bool, int, float, str)) for v in params.values())
    key = None
    if plain:  # a Generator as random_state has no key: its repr is an address
        key = hashlib.sha256(repr((method, map_class, sorted(params.items()), z_source.shape,
                                   z_target.shape)).encode()
                             + z_source.tobytes() + z_target.tobytes()).hexdigest()
    # One fit at a time under the lock: jobs on a thread-based launcher share the memo, and
    # catching warnings is not thread-safe either.
    with _FITS_LOCK:
        hit = _FITS.get(key) if key else None
        if hit is None:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                fitted = make_map(method, path=map_class, **params).fit(z_source, z_target)
            hit = (fitted, tuple(str(w.message) for w in caught))
            if key:
                _FITS[key] = hit
                while len(_FITS) > FIT_MEMO_SIZE:
                    _FITS.popitem(last=False)
        else:
            _FITS.move_to_end(key)
        fitted, messages = hit
        return copy.deepcopy(fitted), messages


def map_source_data(pair: RobotPair, model: NearestNeighbourInverse, settings: Settings,
                    rng: np.random.Generator) -> MappedSource:
    """Fit f on the target's samples and their source replays, then map the source data."""
    target, source = pair.target, pair.source
    d = target.n_joints
    q_t, x_t, _ = model.samples()  # the target's own guided exploration so far
    z_target = np.hstack([q_t, x_t])
    z_source = np.hstack([q_t, source.forward(q_t)])  # the source replays the same commands
    cfg = settings.transfer
    # Drawn whatever the map, so every map of a seed transfers the same source data: PA, LPA and
    # a map of one's own differ by their map alone, paired by seed.
    map_seed = int(rng.integers(2**31 - 1))
    params = {}
    if cfg.method == "lpa":
        params = dict(c_min=cfg.c_min, n_min=cfg.n_min, max_components=cfg.max_components,
                      n_restarts=cfg.n_restarts, reg_covar=cfg.reg_covar, motor_dims=d,
                      random_state=map_seed)
    elif cfg.map_class is not None:  # a map of one's own: map_params, and what LPA gets if it asks
        params = map_arguments(map_class(cfg.method, cfg.map_class), cfg.map_params, motor_dims=d,
                               random_state=map_seed)
    domain_map, messages = _own_map_call(
        cfg, "making or fitting the map", lambda: fit_domain_map(cfg.method, params, z_source, z_target, cfg.map_class))
    for message in messages:  # regularised or merged clusters, EM not converged: one line each
        log.warning("domain map fit: %s", message)
    q_s = source_data(pair, settings, q_t, rng)
    if cfg.map_class is not None and not callable(getattr(domain_map, "transform", None)):
        raise ConfigError(f"transfer.map_class={cfg.map_class}: fit(z_source, z_target) returned "
                          f"{domain_map!r}, not the fitted map (end fit with 'return self')")
    z_hat = np.asarray(_own_map_call(cfg, "transform", lambda: domain_map.transform(
        np.hstack([q_s, source.forward(q_s)]))), dtype=float)
    if cfg.map_class is not None:
        if z_hat.shape != (len(q_s), d + 2):
            raise ConfigError(f"transfer.map_class={cfg.map_class}: transform returned shape "
                              f"{z_hat.shape} for {len(q_s)} rows [q, x]; it must return one row of "
                              f"{d + 2} (the {d} joint angles, then the position) per row")
        bad = int((~np.isfinite(z_hat).all(axis=1)).sum())
        if bad:
            raise ConfigError(f"transfer.map_class={cfg.map_class}: transform returned NaN or "
                              f"infinite values in {bad} of {len(z_hat)} rows")
    q_hat = target.clip(z_hat[:, :d])
    x_hat = z_hat[:, d:]
    errors = np.linalg.norm(target.forward(q_hat) - x_hat, axis=1)
    return MappedSource(domain_map, z_source, q_s, q_hat, x_hat, errors)


def _own_map_call(cfg, what: str, call):
    """``call()``; for a map of one's own (``transfer.map_class``) an exception in it is one
    sentence naming the class, the call and the user's line, not a traceback."""
    try:
        return call()
    except Exception as error:
        if cfg.map_class is None:  # kt's own maps: a bug of kt's, with its traceback
            raise
        raise ConfigError(f"transfer.map_class={cfg.map_class}: {what} failed: {failure(error)}") from None


def log_density(cfg, domain_map, z: np.ndarray) -> np.ndarray:
    """The map's log density of the rows ``z`` (``transfer.filter=density``): one finite number
    or -inf per row from a map of one's own (NaN dropped every point, a scalar kept every one)."""
    values = np.asarray(_own_map_call(cfg, "log_density", lambda: domain_map.log_density(z)), dtype=float)
    if cfg.map_class is not None:
        if values.shape != (len(z),):
            raise ConfigError(f"transfer.map_class={cfg.map_class}: log_density returned shape "
                              f"{values.shape} for {len(z)} rows; it must return one number per row")
        if np.isnan(values).any() or np.isposinf(values).any():
            raise ConfigError(f"transfer.map_class={cfg.map_class}: log_density returned NaN or +inf "
                              f"in {int((np.isnan(values) | np.isposinf(values)).sum())} of {len(z)} rows "
                              "(a log density is finite, or -inf where the density is 0)")
    return values


def transfer(pair: RobotPair, model: NearestNeighbourInverse, settings: Settings,
             rng: np.random.Generator, explorer: GoalBabbling | None = None) -> TransferOutcome:
    """Algorithm 1 and Section IV-B: learn f from correspondences, insert mapped source data."""
    target, source = pair.target, pair.source
    cfg = settings.transfer
    mapped = map_source_data(pair, model, settings, rng)
    domain_map, z_source, q_s = mapped.domain_map, mapped.z_source, mapped.q_s
    q_hat, x_hat, errors = mapped.q_hat, mapped.x_hat, mapped.errors
    keep = np.isfinite(errors)
    if cfg.threshold is not None:
        # The paper's ground-truth filter (Fig. 5); at most the threshold, as transfer_accuracy counts.
        keep &= errors <= cfg.threshold
    if cfg.filter == "density":
        # No ground truth: keep source points as typical, under the correspondences' own mixture
        # model, as all but the filter_quantile least typical correspondences.
        floor = np.quantile(log_density(cfg, domain_map, z_source), cfg.filter_quantile)
        keep &= log_density(cfg, domain_map, np.hstack([q_s, source.forward(q_s)])) >= floor
    first = model.n_stored
    model.partial_fit(q_hat[keep], x_hat[keep], group=TRANSFERRED)
    if explorer is not None and explorer.learner is not None:  # a model of one's own learns them
        explorer.learner.partial_fit(q_hat[keep], x_hat[keep], group=TRANSFERRED)
    elif explorer is not None:
        forgetting = None
        # Under the MLP the nearest-neighbour remedies have no effect (config.py says so and the
        # results record none): forgetting would still retire samples and move n_transferred.
        if cfg.forget_radius is not None and cfg.inverse_model != "mlp":
            limits = target.limits_array
            forgetting = Forgetting(q_hat[keep], np.arange(first, model.n_stored), limits[:, 0],
                                    limits[:, 1], cfg.forget_radius)
        decay = cfg.weight_decay * settings.explorer.rate if cfg.weight_decay is not None else 0.0
        explorer.after_transfer(decay, forgetting)
        if cfg.inverse_model == "mlp":
            # Warm start on everything the robot holds now; online updates then see own data only.
            mlp = MLPInverse(target.joint_limits, target.reach,
                             random_state=int(rng.integers(2**31 - 1)))
            q_all, x_all, _ = model.samples()
            explorer.parametric = mlp.partial_fit(q_all, x_all, epochs=cfg.mlp_epochs, rng=rng)
    return TransferOutcome(
        n_source=len(q_s), n_kept=int(keep.sum()),
        accuracy=transfer_accuracy(target.forward(q_hat), x_hat, settings.evaluation.tolerance),
        n_components=int(getattr(domain_map, "n_components_", 1)),
    )


def _row(settings: Settings, when: float, errors: np.ndarray, model, outcome, before=None) -> dict:
    """One results.csv row; ``before``: the errors of the model just before a transfer made at
    ``when`` (None on every other row)."""
    has_transfer = settings.transfer.method != "none"
    tolerance = settings.evaluation.tolerance
    return {
        "label": settings.run_label,
        "robot": settings.robot.name,
        "transfer": settings.transfer.method,
        "transfer_at": settings.schedule.transfer_at if has_transfer else None,
        "threshold": settings.transfer.threshold if has_transfer else None,
        "seed": settings.seed,
        "time": when,
        "reaching_rate": reaching_rate(errors, tolerance),
        "mean_error": float(errors.mean()),
        "n_own": model.count(0),
        "n_transferred": model.count(TRANSFERRED),
        "transfer_accuracy": outcome.accuracy if outcome else None,
        "reuse_fraction": outcome.reuse_fraction if outcome else None,
        "experiment": settings.experiment,
        "reaching_rate_before_transfer": None if before is None else reaching_rate(before, tolerance),
        "mean_error_before_transfer": None if before is None else float(before.mean()),
    }


def _warn_if_renamed_arms(pair) -> None:
    """Arms of one's own under a packaged robot's name (lengths overridden, ``robot.name`` left as
    it was) would be pooled with that robot's runs: results.csv names the pair, and kt-plot
    averages the runs of one (experiment, robot, label)."""
    from kt.robots import config_options, load_pair

    if pair.name not in config_options("robot"):
        return
    packaged = load_pair(pair.name)
    changed = [side for side in ("source", "target") if getattr(pair, side) != getattr(packaged, side)]
    if changed:
        log.warning("robot.name=%s but robot.%s differ%s from conf/robot/%s.yaml: results.csv will "
                    "call these arms %s (beside that pair's runs kt-plot names their curves by the lengths "
                    "or limits that differ, and it draws the task spaces of conf/robot/%s.yaml); set robot.name to a "
                    "name of your own", pair.name, " and robot.".join(changed),
                    "" if len(changed) > 1 else "s", pair.name, pair.name, pair.name)


def _warn_if_trivial_tolerance(arm, tolerance: float) -> None:
    """A tolerance as large as the workspace: every command reaches every test point (any two
    positions of an arm lie within twice its reach of each other)."""
    if tolerance >= 2 * arm.reach:
        log.warning("evaluation.tolerance=%g m is at least the target's reach across (2 x %g m): any "
                    "command lands within it of every test point, so the reaching rate is 1 from the "
                    "start", tolerance, arm.reach)


def _warn_if_source_limits_narrower(pair) -> None:
    """The correspondences replay the target's commands on the source (q_s = q_t, METHOD.md): a
    source joint whose limits do not hold the target's then replays commands it cannot make."""
    source, target = pair.source.limits_array, pair.target.limits_array
    if source.shape != target.shape:
        return
    off = [f"robot.source.joint_limits[{j}]=[{s_lo:g}, {s_hi:g}] does not hold "
           f"robot.target.joint_limits[{j}]=[{t_lo:g}, {t_hi:g}]"
           for j, ((s_lo, s_hi), (t_lo, t_hi)) in enumerate(zip(source, target))
           if s_lo > t_lo + 1e-6 or s_hi < t_hi - 1e-6]  # a micro-radian: pi/2 typed as 1.5707963
    if off:
        log.warning("%s: the correspondences replay the target's commands on the source (q_s = q_t), "
                    "so some are replays of commands outside the source's limits", "; ".join(off))


def _warn_if_degrees(pair) -> None:
    """Joint limits are radians; limits beyond a full turn are almost surely degrees."""
    beyond = [f"robot.{side}.joint_limits[{j}]=[{lo:g}, {hi:g}]" for side in ("source", "target")
              for j, (lo, hi) in enumerate(getattr(pair, side).limits_array)
              if max(abs(lo), abs(hi)) > 2 * np.pi]
    if beyond:
        log.warning("%s reach%s beyond a full turn (2 pi = 6.283): joint limits are radians (degrees? "
                    "[-90, 90] degrees is [-1.5708, 1.5708])", ", ".join(beyond), "es" if len(beyond) == 1 else "")


def _warn_if_coarse_goal_cells(settings, arm) -> None:
    """Workspace goals are drawn from cells the reachable positions fall in: cells as large as the
    arm's reach make a region far larger than the workspace."""
    cfg = settings.explorer
    if cfg.goal_region == "workspace" and cfg.goal_cell >= arm.reach:
        log.warning("explorer.goal_cell=%g m is at least the target's reach (%g m): the workspace goal "
                    "region is a few such cells, far larger than the workspace (cells of a few cm, the "
                    "default 0.02 m, follow its shape)", cfg.goal_cell, arm.reach)


def _unfilled(cells: np.ndarray, positions: int, n_joints: int) -> str | None:
    """How a joint grid of ``positions`` fails to fill the workspace goal region's ``cells``, or
    None: gaps inside it where no goal falls (more than 5 % of its cells), or, for two joints and
    more, most cells around a grid position of their own (the rule of the evaluation.spacing
    warning; one joint's positions lie on an arc, a band of cells two positions each fill)."""
    gaps = gap_fraction(cells)
    if gaps > 0.05:
        return f"{100 * gaps:.0f} % as many empty cells again lie inside it, gaps where no goal falls"
    if n_joints > 1 and len(cells) > positions // 2:
        return (f"its {len(cells)} cells hold about one grid position each, so goals fall only "
                "around the positions")
    return None


def _warn_if_fine_goal_cells(settings, arm, region) -> None:
    """Cells finer than the joint grid of the workspace goal region can fill: warned of, with the
    first doubling of the cell that fills it (a 9 m arm needs more than the default 0.02 m)."""
    if settings.explorer.goal_region != "workspace":
        return
    how = _unfilled(region.cells, region.positions, arm.n_joints)
    if how is None:
        return
    cell, reachable = settings.explorer.goal_cell, reachable_positions(arm)  # the region's grid
    coarser = next((cell * 2 ** i for i in range(1, 11) if _unfilled(
        workspace_cells(reachable, cell * 2 ** i), len(reachable), arm.n_joints) is None), None)
    log.warning("explorer.goal_cell=%g m is finer than the joint grid the workspace goal region "
                "comes from (%d positions) can fill: %s%s", cell, region.positions, how,
                f" (explorer.goal_cell={coarser:.3g} fills it)" if coarser else "")


def check_threads() -> None:
    """A ConfigError (kt-run's one sentence) if ``KT_THREADS`` cannot be used."""
    problem = threads_problem()
    if problem:
        raise ConfigError(problem)


def run(settings: Settings, progress=None) -> list[dict]:
    """Run the whole schedule; return one row per evaluation (INTERFACE.md columns). Checks the
    settings first (``Settings.validate``: a ConfigError naming the bad value), as kt-run does."""
    settings.validate()
    check_threads()  # a bad KT_THREADS: now, not at the first evaluation large enough to read it
    for sentence in settings.ineffective_options():  # e.g. the scratch job of a threshold sweep
        log.warning("%s", sentence)
    pair = settings.robot.pair()
    _warn_if_renamed_arms(pair)
    target = pair.target
    # The third stream seeds a model of one's own (the first two are as they were before it).
    explorer_rng, transfer_rng, model_rng = np.random.default_rng(
        np.random.SeedSequence(settings.seed)).spawn(3)
    cfg = settings.explorer
    model = NearestNeighbourInverse(k=cfg.k, weights=cfg.weights,
                                    transfer_weight=settings.transfer.weight)
    states = _global_random_states() if cfg.model_class else None  # before its constructor runs
    learner = own_inverse_model(cfg, target, model_rng) if cfg.model_class else None
    explorer = GoalBabbling.create(target, model, explorer_rng, noise=cfg.noise,
                                   goal_region=cfg.goal_region, goal_cell=cfg.goal_cell,
                                   motor_babbling=cfg.motor_babbling, learner=learner,
                                   learner_batch=cfg.model_batch)
    points = evaluation_points(target, settings.evaluation.spacing)
    if len(points) < FEW_TEST_POINTS:
        log.warning("evaluation.spacing=%g m leaves %d test point%s, so the reaching rate moves in "
                    "steps of %.0f %% (a smaller evaluation.spacing gives more)", settings.evaluation.spacing,
                    len(points), "" if len(points) == 1 else "s", 100 / len(points))
    grid = evaluation_grid_positions(target.n_joints)
    if len(points) > grid // 2:  # most grid positions have a cell of their own
        log.warning("evaluation.spacing=%g m is finer than the joint grid the test points come from "
                    "(%d positions) can fill: %d test points, one per grid position rather than one "
                    "per cell", settings.evaluation.spacing, grid, len(points))
    _warn_if_trivial_tolerance(target, settings.evaluation.tolerance)
    _warn_if_degrees(pair)
    _warn_if_coarse_goal_cells(settings, target)
    _warn_if_fine_goal_cells(settings, target, explorer.region)
    if settings.transfer.method != "none":
        _warn_if_source_limits_narrower(pair)
    schedule = settings.schedule
    if schedule.eval_every > schedule.duration:
        log.warning("schedule.eval_every=%g s is longer than schedule.duration=%g s: the run is "
                    "evaluated at 0 s and at its end only%s", schedule.eval_every, schedule.duration,
                    "" if settings.transfer.method == "none" else
                    ", so the report has no point just after the transfer to measure its lift at")
    if cfg.noise > WIDE_NOISE:
        log.warning("explorer.noise=%g is a standard deviation of %g joint ranges: most commands are "
                    "clipped to a joint limit (the default is 0.05)", cfg.noise, cfg.noise)
    evaluator = Evaluator(target, model, points)
    evaluator.parametric = learner
    pending_transfer = settings.transfer.method != "none"
    outcome = None
    rows = []
    started = _time.perf_counter()

    def explore_until(seconds: float) -> None:
        explorer.explore(cfg.samples_by(seconds) - explorer.n_own)

    for when in settings.schedule.evaluation_times():
        before = None
        if pending_transfer and settings.schedule.transfer_at <= when:
            explore_until(settings.schedule.transfer_at)
            if when - settings.schedule.transfer_at <= 1e-9:  # an evaluation at the transfer time:
                before = evaluator.errors()  # its row holds the model's state just before it too
            outcome = transfer(pair, model, settings, transfer_rng, explorer)
            evaluator.parametric = explorer.learner or explorer.parametric
            pending_transfer = False
        explore_until(when)
        rows.append(_row(settings, when, evaluator.errors(), model, outcome, before))
        if progress is not None:
            progress(when, _time.perf_counter() - started)
    if states is not None and _global_random_states() != states:  # kt draws from neither
        log.warning("explorer.model_class=%s drew from numpy's or Python's global random generator, "
                    "which kt does not seed: its runs do not repeat for a seed (draw from the "
                    "random_state its constructor can take)", cfg.model_class)
    return rows
