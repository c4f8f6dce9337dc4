"""The open-loop gait's primitives and the corrective actions' application (REFERENCE.md §4, §6)."""
import numpy as np
import pytest

from simreal.workers.gait.actions import CorrectiveActions
from simreal.workers.gait.joints import JOINT_INDEX
from simreal.workers.gait.open_loop import GaitConfig, OpenLoopGait
from simreal.workers.gait.sequence import WalkSequence

DT = 0.01


def _j(q, name):
    return q[JOINT_INDEX[name]]


def test_phase_advances_by_f_pi_dt_and_wraps():
    gait = OpenLoopGait(GaitConfig(frequency=2.0))
    gait.step(DT)
    assert gait.phase == pytest.approx(2.0 * np.pi * DT)
    for _ in range(200):
        gait.step(DT)
        assert -np.pi < gait.phase <= np.pi
    assert gait.phase == pytest.approx(np.mod(201 * 2 * np.pi * DT + np.pi, 2 * np.pi) - np.pi)


def test_swing_waveform_runs_minus_one_to_one_and_returns_linearly():
    gait = OpenLoopGait()
    c = gait.config
    stop = np.pi - c.swing_stop_offset
    assert gait.swing(c.double_support) == pytest.approx(-1.0)
    assert gait.swing(stop) == pytest.approx(1.0)
    assert gait.swing(c.double_support - 1e-9) == pytest.approx(-1.0, abs=1e-6)  # continuous at the ends
    assert gait.swing(stop + 1e-9) == pytest.approx(1.0, abs=1e-6)
    a, b = stop + 0.5, stop + 1.5  # the return is linear
    mid = gait.swing((a + b) / 2)
    assert mid == pytest.approx((gait.swing(a) + gait.swing(b)) / 2)
    assert all(-1 <= gait.swing(x) <= 1 for x in np.linspace(0, 2 * np.pi, 200, endpoint=False))


def test_leg_lifts_only_in_its_swing_with_height_h():
    gait = OpenLoopGait()
    c = gait.config
    peak = c.double_support + (np.pi - c.double_support) / 2
    assert gait.lift(peak, 0.0) == pytest.approx(c.step_height)
    assert gait.lift(peak, 0.2) == pytest.approx(c.step_height + 0.2 * c.step_height_per_speed)
    assert gait.lift(c.double_support / 2, 0.0) == 0.0 and gait.lift(4.0, 0.0) == 0.0


def test_velocity_follows_the_command_under_the_acceleration_limit():
    gait = OpenLoopGait(GaitConfig(max_acceleration=(0.5, 0.2, 1.0), max_speed=(0.3, 0.1, 0.5)))
    gait.step(DT, (1.0, -1.0, 0.0))
    assert gait.velocity == pytest.approx([0.005, -0.002, 0.0])
    for _ in range(200):
        gait.step(DT, (1.0, -1.0, 0.0))
    assert gait.velocity == pytest.approx([0.3, -0.1, 0.0])  # clipped to max_speed


def test_on_the_spot_the_legs_mirror_each_other_half_a_cycle_apart():
    cfg = GaitConfig(frequency=2.0)  # one step = 50 cycles exactly
    gait = OpenLoopGait(cfg)
    qs = np.array([gait.step(DT) for _ in range(200)])
    k = 137
    for joint in ("hip_pitch", "knee", "ankle_pitch"):
        assert _j(qs[k], f"left_{joint}") == pytest.approx(_j(qs[k + 50], f"right_{joint}"), abs=1e-9)
    for joint in ("hip_roll", "ankle_roll"):
        assert _j(qs[k], f"left_{joint}") == pytest.approx(-_j(qs[k + 50], f"right_{joint}"), abs=1e-9)


def test_walking_forward_swings_the_foot_forward_with_the_calibrated_amplitude():
    cfg = GaitConfig(max_acceleration=(100.0, 1.0, 1.0))
    gait = OpenLoopGait(cfg)
    gait.step(DT, (0.2, 0, 0))
    c = cfg
    stop = np.pi - c.swing_stop_offset
    gait._phase = stop - c.frequency * np.pi * DT  # next step lands on the end of the left swing
    gait.step(DT, (0.2, 0, 0))
    expected = c.halt_leg_y - c.step_gain_x * 0.2 + c.lean_per_speed * 0.2 + c.lift_pitch * gait.lift(stop, 0.2)
    assert gait.legs["left"].angle_y == pytest.approx(expected)


def test_halt_positions_are_the_halt_pose():
    gait = OpenLoopGait()
    q = gait.halt_positions()
    c = gait.config
    alpha = -np.arccos(1 - c.halt_extension)
    assert _j(q, "left_knee") == pytest.approx(-2 * alpha)
    assert _j(q, "right_hip_roll") == pytest.approx(-c.halt_leg_x)
    assert _j(q, "left_ankle_pitch") == pytest.approx(c.halt_foot_y - c.halt_leg_y + alpha)


def _delta(actions: CorrectiveActions, phase: float = 0.3) -> np.ndarray:
    """Joint-target change that the actions cause at one gait state."""
    out = []
    for a in (CorrectiveActions(), actions):
        gait = OpenLoopGait()
        gait._phase = phase
        out.append(gait.step(DT, (0.1, 0, 0), a))
    return out[1] - out[0]


def test_ankle_tilt_adds_to_both_ankles_in_the_model_frame():
    d = _delta(CorrectiveActions(ankle_x=0.02, ankle_y=0.05))
    for side in ("left", "right"):
        assert _j(d, f"{side}_ankle_pitch") == pytest.approx(0.05)
        assert _j(d, f"{side}_ankle_roll") == pytest.approx(0.02)  # same sign: one world roll
    d[[JOINT_INDEX[f"{s}_ankle_{a}"] for s in ("left", "right") for a in ("pitch", "roll")]] = 0
    assert np.allclose(d, 0)


def test_hip_action_rotates_leg_and_foot_rigidly_about_the_hip():
    d = _delta(CorrectiveActions(hip_x=0.03, hip_y=0.04))
    for side in ("left", "right"):
        assert _j(d, f"{side}_hip_pitch") == pytest.approx(0.04)
        assert _j(d, f"{side}_hip_roll") == pytest.approx(0.03)
        assert _j(d, f"{side}_ankle_pitch") == pytest.approx(0.0, abs=1e-12)  # foot keeps its leg angle
        assert _j(d, f"{side}_ankle_roll") == pytest.approx(0.0, abs=1e-12)


def test_arm_action_moves_both_arms_the_same_way():
    d = _delta(CorrectiveActions(arm_x=0.1, arm_y=-0.2))
    for side in ("left", "right"):
        assert _j(d, f"{side}_shoulder_pitch") == pytest.approx(-0.2)
        assert _j(d, f"{side}_shoulder_roll") == pytest.approx(0.1)
    assert _j(d, "left_knee") == 0.0


def test_support_foot_tilt_acts_on_the_support_foot_ramped_over_half_a_radian():
    gait = OpenLoopGait()
    # left leg: support phase is limb phase [π, 2π) = gait phase (−π, 0]
    assert gait.support_weight(np.pi + 0.25) == pytest.approx(0.5)
    assert gait.support_weight(np.pi + 1.0) == 1.0
    assert gait.support_weight(2 * np.pi - 0.1) == pytest.approx(0.2)
    assert gait.support_weight(1.0) == 0.0
    d = _delta(CorrectiveActions(support_foot_y=0.1), phase=-1.5)  # left in mid support
    assert _j(d, "left_ankle_pitch") == pytest.approx(0.1)
    assert _j(d, "right_ankle_pitch") == 0.0


def test_com_shift_is_soft_limited_to_15_mm():
    cfg = GaitConfig()
    small = _delta(CorrectiveActions(com_y=0.001))
    large = _delta(CorrectiveActions(com_y=1.0))
    # hip pitch change = −d / lever; d ≈ u for small u and → 0.015 m for large u
    assert _j(small, "left_hip_pitch") == pytest.approx(-0.001 / cfg.leg_lever, rel=1e-2)
    assert _j(large, "left_hip_pitch") == pytest.approx(-0.015 / cfg.leg_lever, rel=1e-6)
    right = _delta(CorrectiveActions(com_x=1.0))  # feet to −y: a negative model-frame roll, both legs
    assert _j(right, "left_hip_roll") == pytest.approx(-0.015 / cfg.leg_lever, rel=1e-6)
    assert _j(right, "right_hip_roll") == pytest.approx(-0.015 / cfg.leg_lever, rel=1e-6)


def test_walk_sequence_is_three_seconds_on_the_spot_then_forward():
    seq = WalkSequence(forward_speed=0.25, forward_s=5.0)
    assert seq.command(2.99) == (0.0, 0.0, 0.0)
    assert seq.command(3.0) == (0.25, 0.0, 0.0)
    assert seq.duration == 8.0 and not seq.is_done(7.99) and seq.is_done(8.0)
    assert seq.command(8.0) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        WalkSequence(forward_s=-1.0)
