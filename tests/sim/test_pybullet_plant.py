"""The PyBullet plant: standing, the open-loop walk of the default sequence, determinism, the gap knobs."""
import dataclasses
import sys

import numpy as np
import pybullet as p
import pytest

from simreal.workers.gait.actions import CorrectiveActions
from simreal.workers.gait.cost import FallThresholds
from simreal.workers.gait.fused import fused_angles
from simreal.workers.gait.joints import JOINT_INDEX, N_JOINTS
from simreal.workers.gait.open_loop import OpenLoopGait
from simreal.workers.gait.plant import CONTROL_DT, JointCommand
from simreal.workers.gait.sequence import WalkSequence
from simreal.workers.sim.pybullet_plant import (PyBulletPlant, SimConfig, quat_from_rotvec, quat_multiply,
                                                rotate)

FALL = FallThresholds()


def _fell(state) -> bool:
    f = fused_angles(state.extra["true_orientation"])
    return FALL.fell(f.pitch, f.roll, f.hemisphere, state.trunk_height) is not None


def walk(seed: int, sim: SimConfig | None = None, sequence: WalkSequence | None = None,
         actions: CorrectiveActions = CorrectiveActions()) -> dict:
    """The open-loop gait through a walk sequence; positions of the trunk and whether it fell."""
    sequence = sequence or WalkSequence()
    gait = OpenLoopGait()
    with PyBulletPlant(sim, seed=seed) as plant:
        state = plant.reset()
        track, start = [], None
        for k in range(round(sequence.duration / CONTROL_DT)):
            t = k * CONTROL_DT
            plant.write(JointCommand(gait.step(CONTROL_DT, sequence.command(t), actions)))
            state = plant.read()
            track.append(np.concatenate([state.extra["base_position"], state.orientation, state.joint_positions]))
            if start is None and t >= sequence.on_spot_s:
                start = state.extra["base_position"].copy()
            if _fell(state):
                return {"fell": True, "t": t, "track": np.array(track)}
        forward = state.extra["base_position"] - start
        return {"fell": False, "t": state.t, "track": np.array(track),
                "speed": forward[0] / (state.t - sequence.on_spot_s)}


def stand(plant: PyBulletPlant, seconds: float, targets: np.ndarray) -> list:
    states = []
    for _ in range(round(seconds / CONTROL_DT)):
        plant.write(JointCommand(targets))
        states.append(plant.read())
    return states


def test_sim_config_refuses_bad_numerics_and_knobs():
    with pytest.raises(ValueError, match="divide"):
        SimConfig(time_step=0.003)
    with pytest.raises(ValueError, match="push_direction"):
        SimConfig(push_direction="up")
    with pytest.raises(ValueError, match="mass_scale"):
        PyBulletPlant(SimConfig(mass_scale={"tail": 2.0})).close()
    assert SimConfig(time_step=0.001).substeps == 10 and SimConfig().substeps == 2


def test_the_robot_stands_still_for_five_seconds():
    with PyBulletPlant(seed=3) as plant:
        first = plant.reset()
        assert np.linalg.norm(first.orientation) == pytest.approx(1.0)
        assert first.joint_positions.shape == (N_JOINTS,)
        settled = stand(plant, 1.0, plant.initial_positions)
        feet = plant.foot_positions()
        states = settled + stand(plant, 4.0, plant.initial_positions)
        slip = max(np.linalg.norm(plant.foot_positions()[side] - feet[side]) for side in feet)
    assert slip < 0.002  # the soles stay put (no creep): it stands
    last = states[-1]
    assert last.t == pytest.approx(5.0)
    assert not any(_fell(s) for s in states)
    f = fused_angles(last.extra["true_orientation"])
    assert abs(f.pitch) < 0.06 and abs(f.roll) < 0.03
    moved = last.extra["base_position"][:2] - settled[-1].extra["base_position"][:2]
    assert np.linalg.norm(moved) < 0.02  # the trunk sways under the pushes but stays over the feet
    assert 0.53 < last.trunk_height < 0.56 and last.trunk_height == pytest.approx(last.extra["base_position"][2])
    assert np.abs(last.joint_positions - plant.initial_positions).max() < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_open_loop_walk_completes_the_default_sequence_near_the_commanded_speed(seed):
    result = walk(seed)
    assert not result["fell"], f"fell at t = {result['t']:.2f} s"
    commanded = WalkSequence().forward_speed
    assert abs(result["speed"] - commanded) <= 0.3 * commanded, result["speed"]


def test_same_seed_is_bit_identical_and_seeds_differ():
    short = WalkSequence(on_spot_s=1.0, forward_s=1.0)
    a, b, c = walk(7, sequence=short), walk(7, sequence=short), walk(8, sequence=short)
    assert np.array_equal(a["track"], b["track"])
    assert not np.array_equal(a["track"], c["track"])


def test_reset_replays_the_same_world():
    with PyBulletPlant(seed=5) as plant:
        runs = []
        for _ in range(2):
            plant.reset()
            runs.append(np.array([s.orientation for s in stand(plant, 0.5, plant.initial_positions)]))
        plant.reset(seed=6)
        other = np.array([s.orientation for s in stand(plant, 0.5, plant.initial_positions)])
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], other)


def test_low_friction_changes_the_walk():
    seq = WalkSequence(on_spot_s=1.0, forward_s=2.0)
    quiet = SimConfig().without_noise()
    grippy = walk(0, quiet, seq)
    slippery = walk(0, dataclasses.replace(quiet, foot_friction=0.15), seq)
    assert not grippy["fell"]
    # with μ = 0.15 the feet slip: the trunk covers a clearly different distance or falls
    assert slippery["fell"] or abs(slippery["speed"] - grippy["speed"]) > 0.2 * abs(grippy["speed"])


def test_trunk_mass_and_com_offset_change_the_stance():
    quiet = SimConfig().without_noise()
    ankle = JOINT_INDEX["left_ankle_pitch"]
    out = []
    for sim in (quiet, dataclasses.replace(quiet, trunk_com_offset=(0.03, 0.0, 0.0)),
                dataclasses.replace(quiet, trunk_mass_scale=1.5)):
        with PyBulletPlant(sim) as plant:
            plant.reset()
            last = stand(plant, 1.5, plant.initial_positions)[-1]
            error = last.joint_positions[ankle] - plant.initial_positions[ankle]
            out.append((fused_angles(last.extra["true_orientation"]).pitch, error))
    (p0, e0), (p1, _), (_, e2) = out
    assert p1 > p0 + 0.002  # a CoM further forward leans the compliant robot forward
    assert e2 < e0 - 0.002  # a heavier trunk deflects the loaded ankle servos further


def test_command_latency_delays_the_joints_by_whole_cycles():
    quiet = SimConfig().without_noise()
    moves = {}
    for latency in (0, 2):
        with PyBulletPlant(dataclasses.replace(quiet, command_latency_cycles=latency)) as plant:
            plant.reset()
            q = plant.initial_positions.copy()
            before = stand(plant, 0.2, q)[-1].joint_positions[JOINT_INDEX["head_pitch"]]
            q[JOINT_INDEX["head_pitch"]] += 0.3
            trace = [s.joint_positions[JOINT_INDEX["head_pitch"]] for s in stand(plant, 0.05, q)]
            moves[latency] = np.abs(np.array(trace) - before) > 0.005
    # the command written in cycle 0 acts within cycle 0, or — two cycles late — within cycle 2
    assert moves[0][0] and not moves[2][1] and moves[2][2]


def test_pushes_and_sensor_noise_come_from_the_seed():
    quiet = SimConfig().without_noise()
    pushed = dataclasses.replace(quiet, push_force_n=(20.0, 20.0), push_interval_s=0.3, push_duration_s=0.1)
    tracks = []
    for sim in (quiet, pushed):
        with PyBulletPlant(sim, seed=1) as plant:
            plant.reset()
            tracks.append(np.array([s.extra["base_position"] for s in stand(plant, 1.0, plant.initial_positions)]))
    assert np.abs(tracks[1] - tracks[0]).max() > 0.003  # 20 N for 0.1 s moves the trunk
    with PyBulletPlant(seed=1) as plant:  # default noise: the measured orientation is not the true one
        plant.reset()
        s = stand(plant, 0.1, plant.initial_positions)[-1]
        assert 0 < np.linalg.norm(s.orientation - s.extra["true_orientation"]) < 0.05


def test_tilted_ground_places_the_robot_on_the_slope():
    with PyBulletPlant(SimConfig(ground_tilt=(0.0, 0.05)).without_noise()) as plant:
        first = plant.reset()
        states = stand(plant, 1.0, plant.initial_positions)
    # trunk height is measured along the ground normal: the robot stands on the slope, not in it
    assert abs(states[-1].trunk_height - first.trunk_height) < 0.02
    assert not any(_fell(s) for s in states)


def test_positive_ankle_and_hip_actions_tilt_the_trunk_back():
    """The actions' sign convention: a positive sagittal action counteracts a forward (positive) pitch."""
    quiet = SimConfig().without_noise()
    pitch = {}
    for name, actions in (("none", CorrectiveActions()), ("ankle", CorrectiveActions(ankle_y=0.05)),
                          ("hip", CorrectiveActions(hip_y=0.05)), ("roll", CorrectiveActions(ankle_x=0.08))):
        gait = OpenLoopGait()
        targets = gait.halt_positions()
        # the halt pose with the action applied: the gait's joint change at zero velocity, no lift
        gait._phase = -0.5 * np.pi
        delta = gait.step(0.0, (0, 0, 0), actions) - gait.step(0.0, (0, 0, 0))
        with PyBulletPlant(quiet) as plant:
            plant.reset()
            last = stand(plant, 1.0, targets + delta)[-1]
        f = fused_angles(last.extra["true_orientation"])
        pitch[name] = (f.pitch, f.roll)
    assert pitch["ankle"][0] < pitch["none"][0] - 0.02
    assert pitch["hip"][0] < pitch["none"][0] - 0.02
    assert pitch["roll"][1] < pitch["none"][1] - 0.01  # positive x: the trunk rolls to the left


def test_safe_stop_lets_the_robot_collapse_and_close_is_idempotent():
    plant = PyBulletPlant(SimConfig().without_noise())
    plant.reset()
    stand(plant, 0.2, plant.initial_positions)
    plant.safe_stop()
    last = stand(plant, 1.5, plant.initial_positions)[-1]
    assert last.trunk_height < 0.4
    plant.close()
    plant.close()


def test_compliance_and_backlash_let_the_loaded_joints_give():
    quiet = SimConfig().without_noise()
    knee, ankle = JOINT_INDEX["left_knee"], JOINT_INDEX["left_ankle_pitch"]
    errors = {}
    for name, sim in (("stiff", quiet), ("soft", dataclasses.replace(quiet, servo_gain_scale=0.5)),
                      ("play", dataclasses.replace(quiet, backlash_rad=0.04))):
        with PyBulletPlant(sim) as plant:
            plant.reset()
            last = stand(plant, 1.5, plant.initial_positions)[-1]
            errors[name] = last.joint_positions - plant.initial_positions
    assert abs(errors["soft"][ankle]) > 2 * abs(errors["stiff"][ankle])
    # in the play the knee hangs at the edge of its ±0.02 rad band, which the stiff knee never reaches
    assert abs(errors["stiff"][knee]) < 0.005 and 0.015 < abs(errors["play"][knee]) < 0.03


def test_quaternion_helpers_match_scipy():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b, v = rng.normal(size=(3, 3))
        qa, qb = quat_from_rotvec(a), quat_from_rotvec(b)
        m = Rotation.from_rotvec(a).as_matrix()
        assert rotate(qa, v) == pytest.approx(m @ v)
        assert rotate(qa, v, inverse=True) == pytest.approx(m.T @ v)
        w, x, y, z = quat_multiply(qa, qb)
        expected = (Rotation.from_rotvec(a) * Rotation.from_rotvec(b)).as_matrix()
        assert Rotation.from_quat([x, y, z, w]).as_matrix() == pytest.approx(expected)


def test_gyro_is_the_body_rate():
    with PyBulletPlant(SimConfig().without_noise()) as plant:
        plant.reset()
        state = stand(plant, 0.3, plant.initial_positions)[-1]
        world_rate = np.array(p.getBaseVelocity(plant.body, physicsClientId=plant.client)[1])
    assert state.gyro == pytest.approx(rotate(state.extra["true_orientation"], world_rate, inverse=True),
                                       abs=1e-12)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="X display check is Linux-only")
def test_gui_without_a_display_is_a_clear_error(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="display"):
        PyBulletPlant(gui=True)


def test_bad_commands_are_refused_and_the_plant_carries_on():
    with PyBulletPlant(SimConfig().without_noise()) as plant:
        plant.reset()
        q = plant.initial_positions.copy()
        with pytest.raises(ValueError, match="shape"):
            plant.write(JointCommand(q[:5]))
        with pytest.raises(ValueError, match="shape"):
            plant.write(JointCommand(q, np.ones(3)))
        q_bad = q.copy()
        q_bad[0] = np.nan
        with pytest.raises(ValueError, match="non-finite"):
            plant.write(JointCommand(q_bad))
        assert plant.read().t == 0.0  # nothing was stepped
        plant.write(JointCommand(q))
        assert plant.read().t == pytest.approx(CONTROL_DT)
