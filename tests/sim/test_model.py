"""The generated URDF: joint layout, dimensions, masses, inertias and limits as loaded by PyBullet."""
import xml.etree.ElementTree as ET

import pybullet as p
import pytest

from simreal.workers.gait.joints import JOINT_NAMES, JOINTS
from simreal.workers.sim.model import SERVO_SPEED_RAD_S, RobotModelConfig, box_inertia, build_urdf


@pytest.fixture
def loaded(tmp_path):
    """The zero-pose model loaded in a fresh DIRECT client: (client, body, name → joint index)."""
    path = tmp_path / "robot.urdf"
    path.write_text(build_urdf())
    client = p.connect(p.DIRECT)
    body = p.loadURDF(str(path), [0, 0, 1.0], flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
    index = {p.getJointInfo(body, i, physicsClientId=client)[1].decode(): i
             for i in range(p.getNumJoints(body, physicsClientId=client))}
    yield client, body, index
    p.disconnect(physicsClientId=client)


def test_urdf_has_the_twenty_revolute_joints_in_layout_order():
    root = ET.fromstring(build_urdf())
    joints = root.findall("joint")
    assert [j.get("name") for j in joints] == list(JOINT_NAMES)
    assert {j.get("type") for j in joints} == {"revolute"}
    assert len(root.findall("link")) == 21


def test_joint_axes_follow_the_layout(loaded):
    client, body, index = loaded
    expected = {"yaw": (0, 0, 1), "roll": (1, 0, 0), "pitch": (0, 1, 0), "knee": (0, 1, 0), "elbow": (0, 1, 0)}
    for name in JOINT_NAMES:
        axis = p.getJointInfo(body, index[name], physicsClientId=client)[13]
        key = next(k for k in expected if name.endswith(k))
        assert axis == pytest.approx(expected[key]), name


def test_limits_are_the_servos_stall_torque_and_speed(loaded):
    client, body, index = loaded
    for joint in JOINTS:
        info = p.getJointInfo(body, index[joint.name], physicsClientId=client)
        assert info[10] == pytest.approx(joint.stall_torque_nm)
        assert info[11] == pytest.approx(SERVO_SPEED_RAD_S[joint.servo])
    assert SERVO_SPEED_RAD_S["MX-106"] == pytest.approx(5.76, abs=0.01)


def test_masses_sum_to_the_robot_and_pybullet_keeps_the_file_inertia(loaded):
    client, body, index = loaded
    cfg = RobotModelConfig()
    total = sum(p.getDynamicsInfo(body, i, physicsClientId=client)[0] for i in range(-1, len(JOINT_NAMES)))
    assert total == pytest.approx(cfg.total_mass())
    assert 6.4 <= total <= 6.7  # the public model: 6.46 kg (+ shoulder brackets); the paper: 6.6 kg
    thigh = p.getDynamicsInfo(body, index["left_hip_pitch"], physicsClientId=client)
    assert thigh[0] == pytest.approx(0.383)
    assert thigh[2] == pytest.approx(box_inertia(0.383, (0.05, 0.05, 0.2)), rel=1e-5)
    trunk = p.getDynamicsInfo(body, -1, physicsClientId=client)
    assert trunk[3] == pytest.approx((-0.017, 0.0, 0.019))  # the trunk's CoM, from the file


def test_the_standing_robot_is_92_cm_tall_with_the_trunk_at_56_cm(loaded):
    client, body, index = loaded
    cfg = RobotModelConfig()
    assert cfg.trunk_height_standing == pytest.approx(0.5628, abs=1e-4)
    lows, highs = zip(*(p.getAABB(body, i, physicsClientId=client) for i in range(-1, len(JOINT_NAMES))))
    height = max(h[2] for h in highs) - min(l[2] for l in lows)
    assert height == pytest.approx(0.92, abs=0.015)  # AABBs carry a few mm of collision margin
    # the soles (sphere bottoms) sit ankle_to_sole below the ankle axes
    ankle = p.getLinkState(body, index["left_ankle_roll"], physicsClientId=client)[4]
    sole = min(l[2] for l in lows)
    assert ankle[2] - sole == pytest.approx(cfg.ankle_to_sole, abs=0.003)


def test_soles_are_four_corner_spheres(loaded):
    client, body, index = loaded
    shapes = p.getCollisionShapeData(body, index["right_ankle_roll"], physicsClientId=client)
    assert len(shapes) == 4 and {s[2] for s in shapes} == {p.GEOM_SPHERE}
    xs = sorted(s[5][0] for s in shapes)
    assert xs[-1] - xs[0] == pytest.approx(0.208 - 2 * 0.005)


def test_mass_scale_and_com_change_the_generated_model():
    cfg = RobotModelConfig(mass_scale={"trunk": 1.2}, trunk_com=(0.01, 0.0, 0.02))
    trunk = ET.fromstring(build_urdf(cfg)).find("link[@name='trunk']/inertial")
    assert float(trunk.find("mass").get("value")) == pytest.approx(1.805 * 1.2)
    assert trunk.find("origin").get("xyz") == "0.01 0 0.02"
    assert cfg.total_mass() == pytest.approx(RobotModelConfig().total_mass() + 0.2 * 1.805)
