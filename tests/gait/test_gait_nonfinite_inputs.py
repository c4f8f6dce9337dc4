"""Non-finite and extreme inputs to the gait: they raise a clear error, they never become a NaN joint
command or a cost (a fall, a walk that never ends) that the optimizer would record as the gains' doing."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from simreal.workers.gait.controller import GaitController
from simreal.workers.gait.feedback import ACTION_INDEX, E_INDEX, GainMatrix, PlaneConfig
from simreal.workers.gait.filters import ExpIntegrator, smooth_deadband
from simreal.workers.gait.fused import fused_angles
from simreal.workers.gait.joints import JOINT_INDEX, N_JOINTS
from simreal.workers.gait.plant import JointCommand, SensorState
from simreal.workers.gait.scenarios import Parameter, get_scenario
from simreal.workers.gait.sequence import WalkSequence
from simreal.workers.gait.walk import run_walk

UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])
SHORT = get_scenario("ankle2d").with_sequence(on_spot_s=0.2, forward_s=0.2)


def _pitched(theta: float) -> np.ndarray:
    """(w, x, y, z) of a rotation by θ about +y: fused pitch θ."""
    return np.array([math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0])


def _state(t: float, q: np.ndarray = UPRIGHT, height: float | None = 0.5) -> SensorState:
    return SensorState(t=t, orientation=q, gyro=np.zeros(3), joint_positions=np.zeros(N_JOINTS),
                       trunk_height=height)


# ---------------------------------------------------------------- fused angles
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_fused_angles_refuse_a_nonfinite_quaternion(bad: float) -> None:
    # before: the scalar path's clamps turned NaN into θ = φ = −π/2 with the hemisphere flipped (a "fall")
    q = np.array([1.0, 0.0, bad, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        fused_angles(q)
    with pytest.raises(ValueError, match="non-finite"):
        fused_angles(q[None, :])


def test_fused_angles_of_a_quaternion_whose_norm_overflows() -> None:
    """q and c·q are the same orientation; for c = 1e200 ‖q‖² overflows, which made q / ‖q‖ = 0 (upright)."""
    q = np.array([math.cos(0.1), math.sin(0.1), 0.0, 0.0])  # roll φ = 0.2 about +x
    for f in (fused_angles(1e200 * q), fused_angles(1e200 * q[None, :])):
        assert np.asarray(f.roll).item() == pytest.approx(0.2, abs=1e-12)
        assert np.asarray(f.pitch).item() == pytest.approx(0.0, abs=1e-12)


def test_fused_angles_at_the_edges_stay_in_range() -> None:
    # pitch ±π/2 (gimbal edge of asin), upside down (h false), yaw ±π (wrap edge of 2·atan2)
    f = fused_angles(_pitched(math.pi / 2))
    assert f.pitch == pytest.approx(math.pi / 2) and f.hemisphere
    f = fused_angles(np.array([0.0, 1.0, 0.0, 0.0]))  # rotation by π about x
    assert not f.hemisphere and f.roll == pytest.approx(0.0) and f.pitch == pytest.approx(0.0)
    assert fused_angles(np.array([0.0, 0.0, 0.0, -1.0])).yaw == pytest.approx(math.pi)  # −π wraps to +π
    assert fused_angles(np.array([-1.0, 0.0, 0.0, -0.0])).yaw == 0.0


# ---------------------------------------------------------------- filters and configuration
def test_filters_refuse_nan_settings() -> None:
    # before: a NaN deadband radius or half-life made every output NaN, silently
    with pytest.raises(ValueError, match="deadband"):
        smooth_deadband(0.1, math.nan)
    with pytest.raises(ValueError, match="half-life"):
        ExpIntegrator(math.nan, 0.01)


@pytest.mark.parametrize("change", [{"expected_offset": math.nan}, {"expected_mag": math.inf},
                                    {"deadband_p": math.nan}, {"deadband_d": -0.1}, {"i_half_life": math.nan}])
def test_plane_config_refuses_values_that_make_e_nan(change: dict) -> None:
    with pytest.raises(ValueError):
        PlaneConfig(**change)


@pytest.mark.parametrize("gains, bias", [({("ankle_y", "pitch.p"): math.nan}, None),
                                         ({("arm_y", "pitch.d"): -math.inf}, None),
                                         (None, {"com_x": math.inf})])
def test_gain_matrix_refuses_nonfinite_entries(gains: dict | None, bias: dict | None) -> None:
    # a NaN gain anywhere made every action NaN through K_a e (0 · NaN = NaN in the product)
    with pytest.raises(ValueError, match="finite"):
        GainMatrix(gains, bias)


def test_overflowing_activation_has_the_sign_of_the_exact_sum() -> None:
    """u = K_P e_P − K_D e_D with K_P = K_D = 1.7e308, e_P = 1.24, e_D = 5: both terms overflow, inf − inf = NaN;
    the exact u = 1.7e308·(1.24 − 5) < 0 rounds to −inf, which the action limit clips to −1.2."""
    k = GainMatrix({("arm_y", "pitch.p"): 1.7e308, ("arm_y", "pitch.d"): -1.7e308})
    e = np.zeros(6)
    e[E_INDEX["pitch.p"]], e[E_INDEX["pitch.d"]] = 1.24, 5.0
    u = k.activations(e)
    assert u[ACTION_INDEX["arm_y"]] == -math.inf
    assert np.all(np.isfinite(np.delete(u, ACTION_INDEX["arm_y"])))
    limited = get_scenario("arm_ankle4d").limit_actions(u)
    assert limited[ACTION_INDEX["arm_y"]] == -1.2


def test_scenario_refuses_a_nan_parameter_bound() -> None:
    sc = get_scenario("ankle2d")
    bad = dataclasses.replace(sc.parameters[0], upper=math.nan)
    with pytest.raises(ValueError, match="upper bound"):
        dataclasses.replace(sc, parameters=(bad, sc.parameters[1]))
    with pytest.raises(ValueError, match="upper bound"):
        dataclasses.replace(sc, parameters=(Parameter("ankle_tilt.p", 0.0, "ankle_y", "pitch.p"), sc.parameters[1]))


@pytest.mark.parametrize("key", ["on_spot_s", "forward_s", "forward_speed"])
def test_walk_sequence_refuses_a_bool(key: str) -> None:
    with pytest.raises(ValueError, match=key):
        WalkSequence(**{key: True})


# ---------------------------------------------------------------- the controller
def test_huge_gains_give_finite_commands_even_when_their_terms_overflow() -> None:
    # arm_ankle4d's arm_y = K_P e_P − K_D e_D; tilted far (a fall, but update still returns a command) and
    # moving fast, both terms overflow with opposite signs; before: NaN shoulder-pitch targets
    sc = get_scenario("arm_ankle4d")
    huge = {"arm_swing.p": 1.7e308, "arm_swing.d": 1.7e308, "ankle_tilt.p": 0.0, "ankle_tilt.d": 0.0}
    c = GaitController(sc, huge, trace=False)
    c.update(_state(0.0, _pitched(1.2)))
    cmd = c.update(_state(0.01, _pitched(1.3)))
    assert np.all(np.isfinite(cmd.positions))
    zero = GaitController(sc, sc.zero(), trace=False)
    zero.update(_state(0.0, _pitched(1.2)))
    ref = zero.update(_state(0.01, _pitched(1.3)))
    i = JOINT_INDEX["left_shoulder_pitch"]
    assert cmd.positions[i] == pytest.approx(ref.positions[i] - 1.2)  # arm_y clipped at −1.2 rad


def test_controller_refuses_a_nan_time_and_a_nan_trunk_height() -> None:
    # before: t = NaN never reached the sequence's end (the walk ran until it fell); a NaN height passed the
    # fall check silently
    with pytest.raises(ValueError, match="time"):
        GaitController(SHORT, SHORT.zero()).update(_state(math.nan))
    with pytest.raises(ValueError, match="height"):
        GaitController(SHORT, SHORT.zero()).update(_state(0.0, height=math.nan))


@pytest.mark.parametrize("dt", [0.0, -0.01, math.nan])
def test_controller_refuses_a_bad_control_period(dt: float) -> None:
    with pytest.raises(ValueError, match="dt"):
        GaitController(SHORT, SHORT.zero(), dt=dt)


def test_controller_never_returns_a_nonfinite_target(monkeypatch: pytest.MonkeyPatch) -> None:
    c = GaitController(SHORT, SHORT.zero())
    monkeypatch.setattr(c.gait, "step", lambda *a, **k: np.full(N_JOINTS, math.nan))
    with pytest.raises(FloatingPointError, match="non-finite joint targets"):
        c.update(_state(0.0))


def test_controller_does_not_read_gyro_or_joint_positions() -> None:
    # NaN there cannot reach a command: the feedback works on the orientation alone
    a, b = GaitController(SHORT, SHORT.expert), GaitController(SHORT, SHORT.expert)
    for k in range(5):
        s = _state(0.01 * k, _pitched(0.05 * k))
        nan = dataclasses.replace(s, gyro=np.full(3, math.nan), joint_positions=np.full(N_JOINTS, math.nan))
        assert np.array_equal(a.update(s).positions, b.update(nan).positions)


class _GlitchPlant:
    """A plant whose orientation turns NaN at one cycle (an attitude filter fed a corrupt reading)."""

    def __init__(self, glitch_cycle: int) -> None:
        self.glitch, self.n, self.stopped = glitch_cycle, 0, False

    def _state(self) -> SensorState:
        q = np.full(4, math.nan) if self.n == self.glitch else UPRIGHT
        return _state(0.01 * self.n, q)

    def reset(self) -> SensorState:
        self.n = 0
        return self._state()

    def read(self) -> SensorState:
        return self._state()

    def write(self, command: JointCommand) -> None:
        assert np.all(np.isfinite(command.positions))
        self.n += 1

    def safe_stop(self) -> None:
        self.stopped = True

    def close(self) -> None:
        pass


def test_a_nan_orientation_fails_the_walk_instead_of_recording_a_fall() -> None:
    # before: run_walk returned fell=True, "upside down", with the fall cost: a sensor glitch priced as the gains'
    plant = _GlitchPlant(glitch_cycle=5)
    with pytest.raises(ValueError, match="non-finite"):
        run_walk(plant, SHORT, SHORT.zero())
    assert plant.stopped and plant.n == 5
