"""kt.config: every shipped config composes into valid Settings; every bad value is one
ConfigError naming the key, the value and what is allowed (in-process; tests/test_cli.py checks
the same through kt-run)."""

from __future__ import annotations

import re
from dataclasses import asdict
from importlib import resources

import pytest

from kt.config import (
    ConfigError,
    ExplorerConfig,
    ScheduleConfig,
    Settings,
    TransferConfig,
    settings_from_config,
)


def group_options(group: str) -> list[str]:
    folder = resources.files("kt.conf") / group
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


# ----------------------------------------------------------------------------- composition
def test_defaults_are_the_documented_run(settings_for):
    """INTERFACE.md: two-link robots, LPA transfer at 180 s, seed 0."""
    settings = settings_for()
    assert settings.robot.name == "two_link" and settings.transfer.method == "lpa"
    assert settings.schedule.transfer_at == 180.0 and settings.seed == 0
    assert settings.run_label == "lpa@180"
    assert Settings().validate().seed == 0  # the schema's own defaults are valid too


def test_schema_defaults_are_the_default_run_and_scratch_hashes_stay(settings_for):
    """A script building ``Settings()`` in Python runs what ``kt-run`` runs with no arguments (the
    schema said source_data=uniform where both transfer YAMLs say correspondence: another run),
    and a scratch run's config hash is the one kt-run has always recorded for it (resume)."""
    composed, schema = settings_for(), Settings()
    for group in ("explorer", "transfer", "schedule"):
        assert asdict(getattr(schema, group)) == asdict(getattr(composed, group)), group
    assert settings_for("transfer=none").config_hash() == "2bf195e015462375"


# Every preset condition's config hash at seed 3, as kt-run records it in results.json (resume
# compares it): kt 5c0ab22 made these. A change to config_hash or to a packaged config that moves
# one makes kt-run refuse to resume the sweep folders made before it.
PRESET_HASHES = {
    "fig3a/pa@120": "51ed1e4b4ea2bbde",
    "fig3a/pa@180": "021440d4b5db1f17",
    "fig3a/pa@240": "569f0dccbde28930",
    "fig3a/pa@60": "4d8380ad9bdc3cfb",
    "fig3a/scratch": "4b661be698cdf84b",
    "fig3b/lpa@120": "9c3104331530ec00",
    "fig3b/lpa@180": "f8e9828080952543",
    "fig3b/lpa@240": "c26091ee03e138d8",
    "fig3b/lpa@60": "23c664d410045091",
    "fig3b/scratch": "b2d06b3a3fc757c7",
    "fig4/lpa@900": "5b776cd5c834bc41",
    "fig4/scratch": "fdeffb62af0228e1",
    "fig4_uniform/lpa@900": "063f45e600286b14",
    "fig4_uniform/scratch": "5ef6b44b44e47aa7",
    "fig5/lpa@900": "357e4e2f4c1e04d0",
    "fig5/lpa@900_thr0.001": "34905aebecbc588f",
    "fig5/lpa@900_thr0.005": "972bd6d5228093bd",
    "fig5/lpa@900_thr0.01": "84d10b9d6cfb4a24",
    "fig5/lpa@900_thr0.02": "c380b3a4479367c5",
    "fig5/lpa@900_thr0.05": "83073e70f6439d2a",
    "fig5/scratch": "a36ab5d96dd3b205",
    "negative_transfer/decay600": "d5f01bdeb61f6d7b",
    "negative_transfer/density0": "1267e9d54bf309c9",
    "negative_transfer/density0.01": "bef40d98cc42c9b5",
    "negative_transfer/density0.05": "0acd9d1025c3b5da",
    "negative_transfer/density0_forget0.05": "e004a53dece7bcfe",
    "negative_transfer/forget0.05": "33ace85659e85941",
    "negative_transfer/lpa@900": "f99ea7172ec070cc",
    "negative_transfer/mlp": "67b1f7d3ac5e4545",
    "negative_transfer/oracle": "66019a15fd4b622f",
    "negative_transfer/scratch": "6a927b13504348c4",
    "negative_transfer/weight0.3": "063e98926fa4b1e8",
}


def test_every_preset_conditions_config_hash_stays(settings_for):
    """bf375d0 hashed every run without transfer with source_data=uniform: the scratch jobs of
    fig3a, fig3b, fig4 and fig5 (composed on transfer=lpa, so correspondence) got new hashes, and
    kt-run refused to resume their folders ('results of a different configuration')."""
    hashes = {key: settings_for(f"experiment={key.split('/')[0]}", f"condition={key.split('/')[1]}",
                                "seed=3").config_hash() for key in PRESET_HASHES}
    assert hashes == PRESET_HASHES


@pytest.mark.parametrize("robot", group_options("robot"))
@pytest.mark.parametrize("transfer", group_options("transfer"))
def test_every_robot_and_transfer_composes(settings_for, robot, transfer):
    schedule = "three_link" if robot == "three_link" else "two_link"
    settings = settings_for(f"robot={robot}", f"transfer={transfer}", f"schedule={schedule}")
    assert settings.robot.name == robot and settings.transfer.method == transfer
    pair = settings.robot.pair()
    assert pair.source.n_joints == pair.target.n_joints


@pytest.mark.parametrize("experiment", group_options("experiment"))
def test_every_preset_condition_composes_and_its_sweep_names_only_known_conditions(
        compose, experiment):
    full = compose(f"experiment={experiment}", return_hydra_config=True)
    cfg = compose(f"experiment={experiment}")
    conditions = list(cfg.conditions)
    assert conditions, f"experiment {experiment} defines no conditions"
    for name in conditions:  # what `condition=NAME` does, without composing again
        chosen = cfg.copy()
        chosen.condition = name
        assert settings_from_config(chosen).experiment == experiment
    swept = str(full.hydra.sweeper.params.get("condition", "")).split(",")
    assert set(swept) <= set(conditions), f"{experiment} sweeps unknown conditions"


@pytest.mark.parametrize("experiment", group_options("experiment"))
def test_no_condition_of_a_preset_warns_of_an_option_the_user_never_set(compose, experiment):
    """A preset's scratch job holds the transfer YAML's source_data=correspondence, which the
    schema's default is not: every paper sweep's scratch jobs warned that it had no effect."""
    cfg = compose(f"experiment={experiment}")
    for name in cfg.conditions:
        chosen = cfg.copy()
        chosen.condition = name
        assert settings_from_config(chosen).ineffective_options() == [], (experiment, name)


@pytest.mark.parametrize("experiment", group_options("experiment"))
def test_kt_plot_knows_the_robot_pair_of_every_preset(compose, experiment):
    """kt.report.PAPER_ROBOTS decides which rows the paper's figures and claims use."""
    from kt.report import PAPER_ROBOTS

    assert PAPER_ROBOTS[experiment] == compose(f"experiment={experiment}").robot.name


def test_a_condition_applies_its_overrides(settings_for):
    settings = settings_for("experiment=fig5", "condition=lpa@900_thr0.005")
    assert (settings.transfer.method, settings.transfer.threshold) == ("lpa", 0.005)
    assert settings.schedule.transfer_at == 900.0 and settings.robot.name == "three_link"
    assert settings.run_label == "lpa@900 thr=0.005"
    assert settings_for("experiment=fig3a", "condition=scratch").run_label == "scratch"


def test_an_override_of_a_key_the_condition_sets_is_refused_and_of_other_keys_applies(settings_for):
    """The condition was merged over the command line: `condition=lpa@180 transfer=pa` ran LPA."""
    for override, fixed in (("transfer=pa", "transfer.method='lpa'"),
                            ("schedule.transfer_at=100", "schedule.transfer_at=180"),
                            ("transfer.method=pa", "transfer.method='lpa'")):
        with pytest.raises(ConfigError, match=re.escape(f"{override} is not allowed with "
                                                        f"condition=lpa@180 of experiment=fig3b, "
                                                        f"which sets {fixed}")):
            settings_for("experiment=fig3b", "condition=lpa@180", override)
    with pytest.raises(ConfigError, match="which sets transfer.threshold=0.001"):
        settings_for("experiment=fig5", "condition=lpa@900_thr0.001", "transfer.threshold=0.002")
    # A group option conflicts through its method only: the 5000 s schedule keeps lpa@180's time.
    with pytest.raises(ConfigError, match="transfer=pa is not allowed"):
        settings_for("experiment=fig3b", "condition=lpa@180", "transfer=pa")
    long = settings_for("experiment=fig3b", "condition=lpa@180", "schedule=three_link")
    assert (long.schedule.duration, long.schedule.transfer_at) == (5000.0, 180.0)
    # The same value, or a key the condition leaves alone, is fine.
    assert settings_for("experiment=fig3b", "condition=lpa@180", "schedule.transfer_at=180").run_label == "lpa@180"
    chosen = settings_for("experiment=fig5", "condition=lpa@900", "transfer.threshold=0.002", "explorer.k=5")
    assert chosen.run_label == "lpa@900 thr=0.002" and chosen.explorer.k == 5


def test_an_unknown_condition_lists_the_presets_conditions(settings_for):
    with pytest.raises(ConfigError, match=r"condition='nope' is not allowed: valid conditions: "
                                          r"scratch, pa@60, pa@120, pa@180, pa@240"):
        settings_for("experiment=fig3a", "condition=nope")


# ----------------------------------------------------------------------------- bad values
BAD_VALUES = [
    # (override, key named in the message, what the message says is allowed)
    ("schedule.duration=-5", "schedule.duration=-5.0", "positive"),
    ("schedule.duration=0", "schedule.duration=0.0", "positive"),
    ("schedule.duration=inf", "schedule.duration=inf", "positive"),
    ("schedule.duration=nan", "schedule.duration=nan", "positive"),
    ("schedule.duration=1e10", "schedule.duration=1e+10 with schedule.eval_every=60",
     "at most 1,000,000 times.*166,666,667$"),
    ("schedule.duration=1e300", "schedule.duration=1e+300 with schedule.eval_every=60",
     r"at most 1,000,000 times.*this is 1.67e\+298$"),
    ("explorer.rate=1e6", "schedule.duration=1000.0", "at most 100,000,000 samples"),
    ("schedule.eval_every=1e-4", "schedule.duration=1000 with schedule.eval_every=0.0001",
     "at most 1,000,000 times"),
    ("transfer.weight=1e308", "transfer.weight=1e+308", r"at most 1e\+100"),
    ("transfer.mlp_epochs=1000000", "transfer.mlp_epochs=1000000", "from 1 to 100000"),
    ("schedule.eval_every=0", "schedule.eval_every=0.0", "positive"),
    ("schedule.eval_every=-60", "schedule.eval_every=-60.0", "positive"),
    ("schedule.transfer_at=2000", "schedule.transfer_at=2000.0", r"inside the run.*\(1000\)"),
    ("schedule.transfer_at=0", "schedule.transfer_at=0.0", "inside the run"),
    ("schedule.transfer_at=-30", "schedule.transfer_at=-30.0", "inside the run"),
    ("schedule.transfer_at=3", "schedule.transfer_at=3.0", "at least 7 correspondences"),
    ("transfer.threshold=-1", "transfer.threshold=-1.0", "positive"),
    ("transfer.threshold=0", "transfer.threshold=0.0", "positive"),
    ("transfer.c_min=0", "transfer.c_min=0.0", "positive"),
    ("transfer.n_min=1", "transfer.n_min=1", ">= 2 or null"),
    ("transfer.max_components=0", "transfer.max_components=0", ">= 1"),
    ("transfer.n_restarts=0", "transfer.n_restarts=0", "from 1 to 100"),
    ("transfer.reg_covar=-1e-6", "transfer.reg_covar=-1e-06", "positive"),
    ("transfer.n_source=0", "transfer.n_source=0", ">= 1 or null"),
    ("transfer.source_data=random", "transfer.source_data='random'", "uniform, babbling, correspondence"),
    ("transfer.source_spread=-0.1", "transfer.source_spread=-0.1", ">= 0"),
    ("transfer.method=cca", "transfer.method='cca'", "none, pa, lpa"),
    ("explorer.k=0", "explorer.k=0", "from 1 to 1000"),
    ("explorer.k=100000000", "explorer.k=100000000", "from 1 to 1000"),
    ("explorer.noise=-0.1", "explorer.noise=-0.1", ">= 0"),
    ("explorer.weights=gaussian", "explorer.weights='gaussian'", "distance, uniform"),
    ("explorer.goal_region=sphere", "explorer.goal_region='sphere'", "box, workspace"),
    ("explorer.goal_cell=0", "explorer.goal_cell=0.0", "positive"),
    ("explorer.rate=0", "explorer.rate=0.0", "positive"),
    ("explorer.motor_babbling=0", "explorer.motor_babbling=0", ">= 1"),
    ("robot.target.lengths=[0.7,-0.4]", "robot.target.lengths[1]=-0.4", "positive"),
    ("robot.target.lengths=[0.7,0.0]", "robot.target.lengths[1]=0.0", "positive"),
    ("robot.target.lengths=[]", "robot.target.lengths=[]", "1 to 13 link lengths"),
    ("robot.target.lengths=[" + ",".join(["0.1"] * 14) + "]", "robot.target.lengths=[0.1, ",
     "1 to 13 link lengths"),
    ("robot.target.joint_limits=[[0.0,-1.0],[0.4,2.9]]", "robot.target.joint_limits[0]=[0.0, -1.0]",
     "lower < upper"),
    ("robot.target.joint_limits=[[0.4,2.9]]", "robot.target.joint_limits=", "one .* pair per link"),
    ("robot.source.lengths=[0.5,0.5,0.5]", "robot.source.joint_limits=", "one .* pair per link"),
    ("robot.name=", "robot.name=''", "non-empty name"),
    # From a probe of bad input: each ran into an overflow, a 10-minute fit or a merged curve.
    ("explorer.noise=1e308", "explorer.noise=1e+308", "at most 1000"),
    ("transfer.filter_quantile=1", "transfer.filter_quantile=1.0", r"a fraction in \[0, 1\)"),
    ("explorer.goal_cell=1e-300", "explorer.goal_cell=1e-300", "at least 1e-06 m"),
    ("evaluation.spacing=1e-320", "evaluation.spacing=1e-320", "at least 1e-06 m"),
    ("transfer.n_restarts=100000", "transfer.n_restarts=100000", "from 1 to 100"),
    ("label='scratch '", "label='scratch '", "without spaces at its ends"),
    ("seed=-1", "seed=-1", "from 0 to 2\\*\\*63 - 1"),
    # kt-plot read seeds of 2**63 and above as floats: 10**20 and 10**20 + 1 were one seed
    ("seed=100000000000000000000", "seed=100000000000000000000", "from 0 to 2\\*\\*63 - 1"),
    # lengths and limits of 1e160 ended in NaN tracebacks inside the map fit
    ("robot.target.lengths=[0.7,1e160]", "robot.target.lengths[1]=1e+160", "at most 10000 m"),
    ("robot.target.joint_limits=[[0,1],[1,1e160]]", "robot.target.joint_limits[1]=[1, 1e+160]",
     "radians, at most 10000 from zero"),
    ("label=scratch", "label='scratch'", "runs without transfer.*transfer=lpa"),
    ("evaluation.spacing=0", "evaluation.spacing=0.0", "positive"),
    ("evaluation.tolerance=-0.01", "evaluation.tolerance=-0.01", "positive"),
]


@pytest.mark.parametrize("override, key, allowed", BAD_VALUES, ids=[b[0] for b in BAD_VALUES])
def test_each_bad_value_is_one_sentence_naming_key_value_and_what_is_allowed(
        settings_for, override, key, allowed):
    with pytest.raises(ConfigError) as raised:
        settings_for(override)
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith(key), message
    assert " is not allowed: " in message
    assert re.search(allowed, message), message


def test_the_density_filter_needs_lpa_but_not_in_a_run_without_transfer(settings_for):
    with pytest.raises(ConfigError, match=r"transfer.filter='density'.*needs transfer=lpa"):
        settings_for("transfer=pa", "transfer.filter=density")
    assert settings_for("transfer=none", "transfer.filter=density").transfer.filter == "density"


def test_the_nearest_neighbour_remedies_are_not_in_an_mlp_label_and_warned_of(settings_for):
    """The MLP replaces the k-NN model after the transfer: weights, decay and forgetting act on
    nothing, and a label 'lpa@180 w=0.5 tau=100 forget=0.05 mlp' named them as if they did."""
    settings = settings_for("transfer.inverse_model=mlp", "transfer.weight=0.5",
                            "transfer.weight_decay=100", "transfer.forget_radius=0.05")
    assert settings.run_label == "lpa@180 mlp"
    assert settings.ineffective_options() == [
        "transfer.weight=0.5, transfer.weight_decay=100.0, transfer.forget_radius=0.05 have no effect "
        "with transfer.inverse_model=mlp (they act on the nearest-neighbour model, which the MLP "
        "replaces from the transfer on)"]
    assert settings.science() == settings_for("transfer.inverse_model=mlp").science()


def test_transfer_time_is_not_checked_when_nothing_is_transferred(settings_for):
    settings = settings_for("transfer=none", "schedule.transfer_at=5000")
    assert settings.run_label == "scratch"


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)


def test_thresholds_may_be_null(settings_for):
    assert settings_for("transfer.threshold=null").transfer.threshold is None
    assert settings_for("transfer.threshold=0.005").run_label == "lpa@180 thr=0.005"


def test_integer_joint_limits_are_accepted(settings_for):
    settings = settings_for("robot.target.joint_limits=[[-1,0],[0.4,2.9]]")
    assert settings.robot.target.joint_limits == [[-1.0, 0.0], [0.4, 2.9]]


@pytest.mark.parametrize("settings", [
    Settings(explorer=ExplorerConfig(k=1.5)),
    Settings(explorer=ExplorerConfig(motor_babbling=2.5)),
    Settings(transfer=TransferConfig(max_components=2.5)),
], ids=["explorer.k", "explorer.motor_babbling", "transfer.max_components"])
def test_non_integer_counts_are_rejected_without_hydra(settings):
    with pytest.raises(ConfigError, match="integer"):
        settings.validate()


# ----------------------------------------------------------------------------- schedule
@pytest.mark.parametrize("duration, every, expected", [
    (60.0, 30.0, [0.0, 30.0, 60.0]),
    (90.0, 60.0, [0.0, 60.0, 90.0]),
    (60.0, 1000.0, [0.0, 60.0]),
    (1.0, 0.25, [0.0, 0.25, 0.5, 0.75, 1.0]),
    (4.9, 0.7, [0.0, 0.7, 1.4, 2.1, 2.8, 3.5, 4.2, 4.9]),  # 3 * 0.7 is 2.0999999999999996
    (0.35, 0.1, [0.0, 0.1, 0.2, 0.3, 0.35]),  # 3 * 0.1 is 0.30000000000000004
])
def test_evaluation_times_are_every_multiple_and_the_end(duration, every, expected):
    assert ScheduleConfig(duration, every, 30.0).evaluation_times() == expected


def test_paper_schedule_has_eighteen_evaluations(settings_for):
    times = settings_for().schedule.evaluation_times()
    assert times[:3] == [0.0, 60.0, 120.0] and times[-2:] == [960.0, 1000.0] and len(times) == 18


# ----------------------------------------------------------------------------- identity
def test_config_hash_follows_what_decides_the_results(settings_for):
    base = settings_for()
    assert base.config_hash() == settings_for().config_hash()
    assert base.config_hash() != settings_for("seed=1").config_hash()
    assert base.config_hash() != settings_for("transfer=pa").config_hash()
    preset = settings_for("experiment=fig3a", "condition=pa@60")
    assert preset.config_hash() == settings_for("experiment=fig3a", "condition=pa@60").config_hash()


def test_settings_from_python_take_the_schemas_types_as_kt_run_composes_them(settings_for):
    """From a notebook, duration=300 (an int), numpy scalars and arrays: kt-run's floats made
    another config hash (kt-run refused to resume the folder) and another curve in kt-plot, an
    array of lengths could not be written to results.json, numpy joint limits were refused."""
    import json

    import numpy as np

    from kt.config import ArmConfig, RobotConfig

    composed = settings_for("transfer=pa", "schedule.duration=300", "schedule.transfer_at=120", "seed=4")
    given = Settings(transfer=TransferConfig(method="pa"), seed=np.int64(4),
                     schedule=ScheduleConfig(duration=300, eval_every=np.float32(60), transfer_at=120),
                     robot=RobotConfig(source={"lengths": (0.5, 0.5), "joint_limits": composed.robot.source.joint_limits},
                                       target=ArmConfig(np.array([0.7, 0.4]),
                                                        np.array(composed.robot.target.joint_limits))))
    given.experiment = composed.experiment
    assert given.config_hash() == composed.config_hash()
    assert given.science() == composed.science() and json.dumps(given.science())
    assert given.validate().schedule.evaluation_times()[:2] == [0.0, 60.0]
    assert type(given.seed) is int and type(given.robot.target.lengths[0]) is float
    for bad, message in ((dict(explorer=ExplorerConfig(noise="0.1")), "explorer.noise='0.1' is not allowed: it must be a number"),
                         (dict(seed=True), "seed=True is not allowed: it must be an integer"),
                         (dict(transfer=TransferConfig(threshold="a")), "transfer.threshold='a' is not allowed: it must be a number or None"),
                         (dict(robot={"name": "x", "sourc": {}}), "robot={'name': 'x', 'sourc': {}} is not allowed"),
                         (dict(transfer=TransferConfig(method="pa", n_source=10**10)), "transfer.n_source=10000000000 is not allowed")):
        with pytest.raises(ConfigError, match=re.escape(message)):
            Settings(**bad).validate()


def test_science_holds_what_decides_a_curve_and_not_the_names_or_the_seed(settings_for):
    science = settings_for("seed=3", "label=mine", "transfer.source_data=uniform").science()
    assert science["transfer.source_data"] == "uniform" and science["explorer.k"] == 3
    assert science["robot.target.lengths"] == [0.7, 0.4]
    assert not {"seed", "label", "experiment", "condition", "conditions"} & set(science)
    assert science == settings_for("seed=4", "transfer.source_data=uniform").science()
    # Without transfer its options have no effect: scratch runs of a threshold sweep are one curve.
    assert (settings_for("transfer=none", "transfer.threshold=0.005").science()
            == settings_for("transfer=none").science()
            == settings_for("transfer=none", "schedule.transfer_at=60").science()
            == settings_for("transfer=none", "robot.source.lengths=[0.6,0.4]").science())
    # Options that do nothing are left out: source_spread without correspondence source data.
    assert "transfer.source_spread" not in settings_for("transfer.source_data=uniform").science()


def test_minus_zero_is_zero_in_a_label_and_a_hash(settings_for):
    """transfer.filter_quantile=-0.0 was a curve of its own, 'density=-0', with a hash of its own."""
    minus = settings_for("transfer.filter=density", "transfer.filter_quantile=-0.0")
    plus = settings_for("transfer.filter=density", "transfer.filter_quantile=0.0")
    assert minus.run_label == plus.run_label == "lpa@180 density=0"
    assert minus.config_hash() == plus.config_hash()


def test_samples_by_counts_a_rounded_time_whole_and_labels_name_the_weight(settings_for):
    """From a mutation audit: the millionth of a sample's slack in samples_by and the w= of a
    label passed any test (0.7 x 10 is exact in floating point; no test read a weight's label)."""
    from kt.config import ExplorerConfig, preset_settings

    assert 0.29 * 100 < 29 and ExplorerConfig(rate=100).samples_by(0.29) == 29
    assert ExplorerConfig(rate=1).samples_by(179.99999) == 179  # the slack is a millionth, no more
    assert settings_for("transfer.weight=0.3").run_label == "lpa@180 w=0.3"
    labels = preset_settings("negative_transfer")  # {label: settings}: one per condition
    assert "lpa@900 w=0.3" in labels and len(labels) == 11, sorted(labels)  # its 11 conditions, apart
