"""Study files: shipped ones load; bad ones get an error that names the key."""
from importlib import resources

import pytest

from simreal.studies import StudyError, load_study, parse_override, parse_study, shipped_studies

BASE = """
name = "t"
[task]
kind = "function"
function = "forrester"
[parameters]
x1 = [0.0, 1.0]
"""


def test_every_shipped_study_loads():
    names = shipped_studies()
    assert "forrester" in names
    for name in names:
        study = load_study(name)
        assert study.name == name
        assert all(lo < hi for lo, hi in study.bounds.values())


def test_defaults_are_the_papers():
    study = parse_study(BASE)
    assert study.fidelities["sim"].cost == 10.0 and study.fidelities["real"].cost == 50.0
    assert study.model.lengthscale_fraction == 0.125 and study.model.alpha == 0.25
    assert (study.model.mean_sim, study.model.mean_error) == (53.3502, -37.1385)
    assert study.termination.velocity == 0.9


def test_a_study_file_by_path(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(BASE.replace('"t"', '"mine"'))
    assert load_study(path).name == "mine"
    assert load_study(str(path)).bounds == {"x1": (0.0, 1.0)}


@pytest.mark.parametrize(
    "extra, key",
    [
        ("[model]\nlenghtscale_fraction = 0.2\n", "model.lenghtscale_fraction"),
        ("[fidelities.sim]\ncost = -1\n", "fidelities.sim.cost"),
        ("[fidelities.real]\ncost = 0\n", "fidelities.real.cost"),
        ("[fidelities.lab]\ncost = 3\n", "fidelities.lab"),
        ("colour = 'red'\n", "colour"),
        ("[termination]\nvelocity = 1.5\n", "termination.velocity"),
        ("[safety]\nmax_fall_probability = 2\n", "safety.max_fall_probability"),
        ("[fidelities.sim]\nrepeats = 2.5\n", "fidelities.sim.repeats"),
        ("[safety]\nsafe_start = { x1 = 0.5 }\n", "safety.safe_start"),  # needs max_real_cost
        ("[safety]\nmax_real_cost = 50\nsafe_start = { x2 = 0.5 }\n", "safety.safe_start.x2"),
        ("[safety]\nmax_real_cost = 50\nsafe_start = { x1 = 1.5 }\n", "safety.safe_start.x1"),
        ("[safety]\nmax_real_cost = 50\nstep = 0\n", "safety.step"),
        ("[safety]\nmax_real_cost = 50\nconfidence = -1\n", "safety.confidence"),
        ("[safety]\nmax_real_cost = 50\nanchor_margin = 3\n", "safety.anchor_margin"),  # needs step
        ("[safety]\nmax_real_cost = 50\nstep = 0.1\nanchor_margin = -1\n", "safety.anchor_margin"),
        ("[safety]\nmax_real_cost = 50\nstep = 0.1\nanchor_margin = 'x'\n", "safety.anchor_margin"),
        ("[safety]\nrecommend_fall_cost = 0\n", "safety.recommend_fall_cost"),
        ("[safety]\nrecommend_fall_cost = nan\n", "safety.recommend_fall_cost"),
        ("[safety]\nrecommend_fall_cost = true\n", "safety.recommend_fall_cost"),
        ("[termination]\nmin_real_trials = -2\n", "termination.min_real_trials"),
        ("[termination]\nmin_real_trials = 1.5\n", "termination.min_real_trials"),
        ("[model]\nhyperparameters = 'fit_all'\n", "model.hyperparameters must be one of 'fixed', 'fit'"),
        ("[model]\nrepresenters = 1\n", "model.representers must be ≥ 2"),
        ("[model]\nrepresenters = 500\n", "model.representers must be ≤ 400"),
    ],
)
def test_bad_keys_and_values_are_named(extra, key):
    with pytest.raises(StudyError, match=key.replace(".", r"\.")):
        parse_study(BASE + extra)


def test_reversed_bounds_are_named():
    with pytest.raises(StudyError, match=r"parameters\.x1: bounds reversed"):
        parse_study(BASE.replace("[0.0, 1.0]", "[1.0, 0.0]"))


@pytest.mark.parametrize("bounds, match", [
    ("[-1e308, 1e308]", "wider than a float holds"),
    ("[1000.0, 1000.0001]", "too narrow for values of this size"),
])
def test_bounds_the_optimizer_cannot_resolve_are_named(bounds, match):
    with pytest.raises(StudyError, match=r"parameters\.x1: .*" + match):
        parse_study(BASE.replace("[0.0, 1.0]", bounds))


def test_a_narrow_range_near_zero_and_a_wide_one_stay_allowed():
    assert parse_study(BASE.replace("[0.0, 1.0]", "[0.0, 1e-9]")).bounds["x1"] == (0.0, 1e-9)
    assert parse_study(BASE.replace("[0.0, 1.0]", "[-1e300, 1e300]")).bounds["x1"] == (-1e300, 1e300)
    assert parse_study(BASE.replace("[0.0, 1.0]", "[1000.0, 1000.01]")).bounds["x1"] == (1000.0, 1000.01)


def test_unknown_study_name_lists_the_shipped_ones():
    with pytest.raises(StudyError, match="forrester"):
        load_study("no_such_study")


def test_invalid_toml_is_reported():
    with pytest.raises(StudyError, match="not valid TOML"):
        parse_study("name = \n")


def test_overrides_replace_keys_and_are_validated():
    study = load_study("forrester", {"termination.max_iterations": 25, "fidelities.sim.cost": 2.0})
    assert study.termination.max_iterations == 25
    assert study.fidelities["sim"].cost == 2.0
    # the study as run is written back as TOML and reads the same
    assert parse_study(study.source) == study
    with pytest.raises(StudyError, match="fidelities.sim.cost"):
        load_study("forrester", {"fidelities.sim.cost": -1})


def test_override_syntax():
    assert parse_override("termination.max_iterations=12") == ("termination.max_iterations", 12)
    assert parse_override("task.function=branin") == ("task.function", "branin")
    assert parse_override("parameters.x1=[0.0, 0.5]") == ("parameters.x1", [0.0, 0.5])
    with pytest.raises(StudyError, match="KEY=VALUE"):
        parse_override("nonsense")


def test_gait_studies_match_their_scenarios():
    from simreal.workers.gait.scenarios import get_scenario

    gait = [load_study(n) for n in shipped_studies() if load_study(n).task["kind"] == "gait"]
    assert {s.name for s in gait} >= {"ankle2d", "arm_ankle4d"}
    for study in gait:
        scenario = get_scenario(study.task["scenario"])
        assert study.bounds == dict(scenario.bounds), study.name


def test_the_real_safe_set_reaches_the_optimizer():
    from simreal.optimizer.daemon import make_optimizer

    study = parse_study(BASE + "[safety]\nmax_real_cost = 40\nconfidence = 2.5\nstep = 0.1\n"
                        "safe_start = { x1 = 0.25 }\n")
    assert (study.safe_cost_limit, study.safe_confidence, study.safe_step) == (40.0, 2.5, 0.1)
    opt = make_optimizer(study, seed=0)
    assert opt.safety.max_cost == 40.0 and opt.safety.beta == 2.5 and opt.safety.step == 0.1
    assert opt.safety.seeds.tolist() == [[0.25]]
    assert opt.safety.anchor_margin is None  # off unless the study sets it
    assert make_optimizer(parse_study(BASE), seed=0).safety is None  # off unless the study asks
    held = parse_study(BASE + "[safety]\nmax_real_cost = 40\nstep = 0.1\nanchor_margin = 3\n")
    assert make_optimizer(held, seed=0).safety.anchor_margin == 3.0
    assert make_optimizer(held, seed=0).recommend_fall_cost is None  # off unless the study sets it
    # the recommendation's fall cost needs no safe set: it prices the fall classifier's P_fall
    priced = parse_study(BASE + "[safety]\nrecommend_fall_cost = 100\n")
    assert make_optimizer(priced, seed=0).recommend_fall_cost == 100.0
    assert make_optimizer(priced, seed=0).safety is None


def test_a_min_real_trials_floor_out_of_reach_is_capped_to_the_robots_budget():
    study = parse_study(BASE + "[termination]\nmin_real_trials = 10\nmax_iterations = 30\n"
                               "[budget]\nmax_real_trials = 5\n")
    assert study.termination.min_real_trials == 5
    short = load_study("ankle2d", overrides={"termination.max_iterations": 8})
    assert short.termination.min_real_trials == 8  # a short run: the floor is the whole run
    assert short.termination.min_iterations == 8  # the study's 20, capped: `--set` of max_iterations alone works
    assert load_study("ankle2d").termination.min_real_trials == 12


GAIT = """
name = "g"
[task]
kind = "gait"
scenario = "ankle2d"
[parameters]
"ankle_tilt.p" = [0.0, 1.5]
"ankle_tilt.d" = [0.0, 0.3]
"""


@pytest.mark.parametrize(
    "check, key",
    [
        ("repeats = 0", "safety.check.repeats"),
        ("repeats = 4\nmax_falls = 4", "safety.check.max_falls"),
        ("max_falls = -1", "safety.check.max_falls"),
        ("colour = 1", "safety.check.colour"),
        ("sim = { command_latency = 3 }", "safety.check.sim.command_latency"),
        ("sim = { command_latency_cycles = -1 }", "safety.check.sim"),
        ("sim = 3", "safety.check.sim"),
        ("fall_evidence = 1", "safety.check.fall_evidence"),
    ],
)
def test_a_bad_safety_check_is_named(check, key):
    with pytest.raises(StudyError, match=key.replace(".", r"\.")):
        parse_study(GAIT + "[safety.check]\n" + check + "\n")


def test_the_safety_check_needs_walks_to_simulate():
    with pytest.raises(StudyError, match="task.kind = 'gait'"):
        parse_study(BASE + "[safety.check]\nrepeats = 4\n")


def test_the_safety_check_is_off_in_the_shipped_studies_and_one_override_turns_it_on():
    for name in ("ankle2d", "arm_ankle4d"):
        assert load_study(name).safety_check is None  # measured: it did not help here (README)
        check = load_study(name, {"safety.check.sim": {"command_latency_cycles": 3}}).safety_check
        assert (check.repeats, check.max_falls, check.sim, check.fall_evidence) == (
            8, 0, {"command_latency_cycles": 3}, True)
    study = parse_study(GAIT + "[safety.check]\nsim = { ground_tilt = [0.0, 0.05] }\n")
    assert study.safety_check.sim == {"ground_tilt": [0.0, 0.05]} and study.safety_check.repeats == 8
    assert parse_study(study.source) == study  # written back as TOML, it reads the same
    assert parse_study(GAIT).safety_check is None
    from simreal.optimizer.daemon import make_optimizer

    off = parse_study(GAIT + "[safety]\nmax_real_cost = 50\nstep = 0.1\n[safety.check]\nfall_evidence = false\n")
    assert off.safety_check.fall_evidence is False and make_optimizer(off, 0).refused_fall_evidence is False


# ---------------------------------------------------------------- what the workers run: scenario, function, names
def test_an_unknown_scenario_or_function_is_refused_naming_the_known_ones():
    with pytest.raises(StudyError, match=r"task\.scenario.*'nope'.*ankle2d, arm_ankle4d"):
        parse_study(GAIT.replace('scenario = "ankle2d"', 'scenario = "nope"'))
    with pytest.raises(StudyError, match=r"task\.scenario.*ankle2d, arm_ankle4d"):
        load_study("ankle2d", {"task.scenario": "nope"})
    with pytest.raises(StudyError, match=r"task\.function.*'sine'.*branin, forrester"):
        parse_study(BASE.replace('function = "forrester"', 'function = "sine"'))


@pytest.mark.parametrize(
    "text, key, known",
    [
        (GAIT.replace('"ankle_tilt.p" = ', '"ankle_p" = '), "parameters.ankle_p", "ankle_tilt.p, ankle_tilt.d"),
        (GAIT.replace('"ankle_tilt.d" = [0.0, 0.3]\n', ''), "parameters", "ankle_tilt.d"),  # missing
        (GAIT + '"arm_swing.p" = [0.0, 6.0]\n', "parameters.arm_swing.p", "ankle_tilt.p, ankle_tilt.d"),
        (BASE.replace("x1 = ", "x = "), "parameters.x", "x1"),
        (BASE.replace('"forrester"', '"branin"'), "parameters", "x2"),  # branin has x1 and x2
        (BASE + "x2 = [0.0, 1.0]\n", "parameters.x2", "x1"),
    ],
)
def test_parameters_must_be_the_scenarios_or_the_functions(text, key, known):
    with pytest.raises(StudyError, match=key.replace(".", r"\.") + ".*" + known.replace(".", r"\.")):
        parse_study(text)


def test_parameter_names_of_a_shipped_study_changed_by_hand_are_refused():
    text = (resources.files("simreal.studies") / "ankle2d.toml").read_text()
    renamed = text.replace('"ankle_tilt.p" = [0.0, 1.5]', '"ankle_p" = [0.0, 1.5]').replace(
        'safe_start = { "ankle_tilt.p" = 0.1', 'safe_start = { "ankle_p" = 0.1')
    with pytest.raises(StudyError, match=r"parameters\.ankle_p.*ankle_tilt\.p"):
        parse_study(renamed)


def test_bounds_wider_than_the_scenarios_box_stay_allowed():
    # a lab may search wider in simulation; a robot walks its own limits (workers/robot/limits.py)
    wide = parse_study(GAIT.replace("[0.0, 1.5]", "[-5.0, 50.0]"))
    assert wide.bounds["ankle_tilt.p"] == (-5.0, 50.0)
    assert parse_study(BASE.replace("[0.0, 1.0]", "[-1.0, 2.0]")).bounds == {"x1": (-1.0, 2.0)}
    assert load_study("ankle2d", {"parameters.ankle_tilt.p": [-5.0, 50.0]}).bounds["ankle_tilt.p"] == (-5.0, 50.0)


# ---------------------------------------------------------------- the walk: a sequence that ends
@pytest.mark.parametrize(
    "sequence, key",
    [
        ("{ forward_s = inf }", "task.sequence.forward_s"),
        ("{ on_spot_s = nan }", "task.sequence.on_spot_s"),
        ("{ forward_s = 1e9 }", "task.sequence.forward_s"),
        ("{ forward_s = 300.5 }", "task.sequence.forward_s"),
        ("{ on_spot_s = -1.0 }", "task.sequence.on_spot_s"),
        ("{ forward_speed = nan }", "task.sequence.forward_speed"),
        ("{ forward_speed = inf }", "task.sequence.forward_speed"),
        ("{ forward_s = 'long' }", "task.sequence.forward_s"),
        ("{ forward_s = true }", "task.sequence.forward_s"),
        ("{ foward_s = 2.0 }", "task.sequence.foward_s"),  # misspelt
        ("3", "task.sequence"),
        ("{ on_spot_s = 0, forward_s = 0 }", "task.sequence: on_spot_s"),  # + forward_s = 0: no walk
    ],
)
def test_a_walk_sequence_that_would_not_end_or_is_misspelt_is_refused(sequence, key):
    with pytest.raises(StudyError, match=key.replace(".", r"\.")):
        parse_study(GAIT.replace('scenario = "ankle2d"', f'scenario = "ankle2d"\nsequence = {sequence}'))


@pytest.mark.parametrize("speed", [0.61, -1.0, 2.0])
def test_a_walk_faster_than_the_gait_walks_is_refused(speed):
    # the gait clips its command at 0.6 m/s: the study would walk slower than it says
    with pytest.raises(StudyError, match=rf"task\.sequence\.forward_speed .*the gait's top speed\), got {speed}"):
        parse_study(GAIT.replace('scenario = "ankle2d"',
                                 f'scenario = "ankle2d"\nsequence = {{ forward_speed = {speed} }}'))


def test_the_walk_sequence_accepts_what_walk_sequence_has_up_to_the_longest_phase():
    from simreal.workers.gait.sequence import MAX_PHASE_S

    assert MAX_PHASE_S == 300.0
    study = parse_study(GAIT.replace('scenario = "ankle2d"', 'scenario = "ankle2d"\n'
                                     f'sequence = {{ on_spot_s = 1, forward_s = {MAX_PHASE_S}, forward_speed = 0.6 }}'))
    assert study.task["sequence"] == {"on_spot_s": 1, "forward_s": 300.0, "forward_speed": 0.6}
    assert parse_study(study.source) == study
    short = load_study("ankle2d", {"task.sequence.forward_s": 2.0})  # the README's short run
    assert short.task["sequence"] == {"forward_s": 2.0}
    with pytest.raises(StudyError, match=r"task\.sequence\.forward_s"):
        load_study("ankle2d", {"task.sequence": {"forward_s": float("inf")}})
    with pytest.raises(StudyError, match=r"task\.sequence\.bogus.*forward_s, forward_speed, on_spot_s"):
        load_study("ankle2d", {"task.sequence": {"bogus": 1}})


# ---------------------------------------------------------------- what the broker accepts
def test_repeats_above_the_brokers_limit_are_refused_naming_it():
    from simreal.protocol.messages import REQUESTS, ProtocolError, validate
    from simreal.studies.schema import MAX_REPEATS

    for fidelity in ("sim", "real"):
        with pytest.raises(StudyError, match=rf"fidelities\.{fidelity}\.repeats.*100000"):
            parse_study(BASE + f"[fidelities.{fidelity}]\nrepeats = 100001\n")
        assert parse_study(BASE + f"[fidelities.{fidelity}]\nrepeats = 100000\n").fidelities[fidelity].repeats == 100000
    with pytest.raises(StudyError, match=r"fidelities\.sim\.repeats"):
        load_study("ankle2d", {"fidelities.sim.repeats": 10**9})
    # the schema's limit is the broker's: a submit with MAX_REPEATS passes, one more does not
    submit = dict(v=1, study="s", fidelity="sim", params={"x1": 0.5}, seed=0, trial_id="t1")
    assert validate(REQUESTS["submit"], {**submit, "repeats": MAX_REPEATS}, "submit")["repeats"] == MAX_REPEATS
    with pytest.raises(ProtocolError, match="repeats"):
        validate(REQUESTS["submit"], {**submit, "repeats": MAX_REPEATS + 1}, "submit")


# ---------------------------------------------------------------- the pessimistic simulation of [safety.check]
@pytest.mark.parametrize(
    "sim, key",
    [
        ("time_step = inf", "time_step"),  # 0 physics substeps: simulated time never advances
        ("time_step = 1e8", "time_step"),
        ("time_step = 0.02", "time_step"),  # longer than the control period
        ("time_step = nan", "time_step"),
        ("solver_iterations = 2.5", "solver_iterations"),
        ("solver_iterations = true", "solver_iterations"),
        ("orientation_noise_rad = -1.0", "orientation_noise_rad"),
        ("gyro_bias_rad_s = nan", "gyro_bias_rad_s"),
        ("mass_scale = { thigh = -1.0 }", "mass_scale"),
        ("mass_scale = { thigh = nan }", "mass_scale"),
        ("mass_scale = { thgh = 1.1 }", "mass_scale"),  # no such link kind
        ("mass_scale = 2", "mass_scale"),
        ("foot_friction = nan", "foot_friction"),
        ("ground_friction = 0", "ground_friction"),
        ("gravity = nan", "gravity"),
        ("gravity = -9.81", "gravity"),
        ("trunk_mass_scale = inf", "trunk_mass_scale"),
        ("trunk_com_offset = [0.0, 0.01]", "trunk_com_offset"),
        ("ground_tilt = [nan, 0.0]", "ground_tilt"),
        ("push_force_n = [1.0, inf]", "push_force_n"),
        ("push_duration_s = -0.1", "push_duration_s"),
        ("friction_anchor = 1", "friction_anchor"),
        ("push_direction = 3", "push_direction"),
        ("command_latency_cycles = 1.5", "command_latency_cycles"),
        ("leg_torque_nm = -8.0", "leg_torque_nm"),
    ],
)
def test_the_safety_checks_simulation_is_validated_when_the_study_is_read(sim, key):
    with pytest.raises(StudyError, match=rf"safety\.check\.sim\.{key}"):
        parse_study(GAIT + "[safety.check]\nsim = { " + sim + " }\n")


def test_a_sane_pessimistic_simulation_still_parses():
    sim = ("command_latency_cycles = 3, time_step = 0.0025, solver_iterations = 50, mass_scale = { thigh = 1.1 }, "
           "foot_friction = 0.6, gravity = 9.7, ground_tilt = [0.0, -0.02], trunk_com_offset = [0.01, 0, 0], "
           "push_force_n = [0, 0], orientation_noise_rad = 0, quantize_encoders = false")
    study = parse_study(GAIT + "[safety.check]\nsim = { " + sim + " }\n")
    assert study.safety_check.sim["mass_scale"] == {"thigh": 1.1}
    assert parse_study(study.source) == study
