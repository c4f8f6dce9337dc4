"""The simulated igus Humanoid Open Platform: a URDF generated in code (REFERENCE.md §3).

92 cm, ≈ 6.5 kg, 20 DoF in `simreal.workers.gait.joints` order and names. Every link frame sits on its
joint's axis with the trunk's orientation at the zero pose (straight legs, arms hanging), so each joint's
axis is a unit vector: hip yaw / neck yaw +z, hip roll / ankle roll / shoulder roll +x, all pitch joints
and the knees / elbows +y. Chains:

    trunk ─ hip_yaw ─ hip_roll ─ hip_pitch(thigh) ─ knee(shank) ─ ankle_pitch ─ ankle_roll(foot)
    trunk ─ shoulder_pitch ─ shoulder_roll(upper arm) ─ elbow(lower arm)
    trunk ─ neck_yaw ─ head_pitch(head)

Inertias are those of solid boxes (or a sphere for the head) of each link's mass, written into the URDF;
load it with `p.URDF_USE_INERTIA_FROM_FILE`. For speed the collision geometry is primitive: each sole is
four corner spheres (a box sole touches at 1–2 points and rocks, REFERENCE.md §8), the trunk, limbs and
head are boxes/a sphere that only matter when the robot falls (self-collision is off). Joint `effort` is
the servo's stall torque at 12 V (MX-64 6.0 Nm, MX-106 8.4 Nm), `velocity` its no-load speed.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from xml.sax.saxutils import quoteattr

import numpy as np

from simreal.workers.gait.joints import JOINTS, JOINT_NAMES

# No-load speed at 12 V in rad/s (ROBOTIS e-manual: MX-64 63 rpm, MX-106 55 rpm).
SERVO_SPEED_RAD_S = {"MX-64": 63 * 2 * np.pi / 60, "MX-106": 55 * 2 * np.pi / 60}

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class RobotModelConfig:
    """Dimensions (m) and masses (kg) of the model; defaults from the robot's public model (§3).

    `mass_scale` multiplies the mass (and inertia) of the named links, e.g. {"trunk": 1.1}; `trunk_com`
    is the trunk's centre of mass in the trunk frame. Both are the knobs a reality gap turns.
    """

    hip_yaw_offset: Vec3 = (-0.02025, 0.055, -0.080)  # left; right mirrors y
    hip_roll_drop: float = 0.0438
    thigh_length: float = 0.200
    shank_length: float = 0.200
    ankle_to_sole: float = 0.039
    foot_size: Vec3 = (0.208, 0.132, 0.049)
    foot_offset: Vec3 = (0.010, 0.008, 0.0)  # foot box centre from the ankle axis (x fwd, y outward)
    sole_sphere_radius: float = 0.005
    shoulder_offset: Vec3 = (-0.0205, 0.0745, 0.1075)
    upper_arm_length: float = 0.159
    lower_arm_length: float = 0.155
    neck_offset: Vec3 = (-0.0285, 0.0, 0.1365)
    head_pitch_offset: float = 0.050  # head pitch axis above the neck yaw joint
    head_radius: float = 0.070
    trunk_size: Vec3 = (0.12, 0.17, 0.20)
    trunk_box_centre: Vec3 = (-0.02, 0.0, 0.035)
    trunk_com: Vec3 = (-0.017, 0.0, 0.019)
    masses: dict[str, float] = field(
        default_factory=lambda: {
            "trunk": 1.805, "hip_yaw": 0.073, "hip_roll": 0.359, "thigh": 0.383, "shank": 0.206,
            "ankle": 0.359, "foot": 0.149, "shoulder": 0.020, "upper_arm": 0.258, "lower_arm": 0.235,
            "neck": 0.156, "head": 0.407,
        }
    )
    mass_scale: dict[str, float] = field(default_factory=dict)

    def mass(self, kind: str) -> float:
        return self.masses[kind] * self.mass_scale.get(kind, 1.0)

    @property
    def leg_length(self) -> float:
        """Hip-pitch axis to sole with straight legs (m)."""
        return self.thigh_length + self.shank_length + self.ankle_to_sole

    @property
    def trunk_height_standing(self) -> float:
        """Height of the trunk origin above the ground at the zero pose (m); ≈ 0.563."""
        return -self.hip_yaw_offset[2] + self.hip_roll_drop + self.leg_length

    def total_mass(self) -> float:
        per_side = ("hip_yaw", "hip_roll", "thigh", "shank", "ankle", "foot", "shoulder", "upper_arm",
                    "lower_arm")
        return self.mass("trunk") + self.mass("neck") + self.mass("head") + 2 * sum(
            self.mass(k) for k in per_side)

    def key(self) -> tuple:
        """A hashable identity of the geometry, for caching generated URDFs."""
        return tuple((f.name, tuple(sorted(getattr(self, f.name).items())) if isinstance(
            getattr(self, f.name), dict) else getattr(self, f.name)) for f in fields(self))


def box_inertia(mass: float, size: Vec3) -> Vec3:
    """Principal inertia of a solid box: I_x = m (b² + c²) / 12 etc."""
    a, b, c = size
    return (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12, mass * (a * a + b * b) / 12)


def _fmt(v) -> str:
    return " ".join(f"{x:.6g}" for x in v)


@dataclass
class _Link:
    name: str
    mass: float
    com: Vec3
    inertia: Vec3
    visuals: list[str] = field(default_factory=list)  # geometry XML with origin
    collisions: list[str] = field(default_factory=list)

    def xml(self) -> str:
        ixx, iyy, izz = self.inertia
        parts = [f'  <link name="{self.name}">',
                 f'    <inertial><origin xyz="{_fmt(self.com)}" rpy="0 0 0"/><mass value="{self.mass:.6g}"/>'
                 f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'
                 f'</inertial>']
        parts += [f"    <visual>{v}</visual>" for v in self.visuals]
        parts += [f"    <collision>{c}</collision>" for c in self.collisions]
        parts.append("  </link>")
        return "\n".join(parts)


def _box(centre: Vec3, size: Vec3) -> str:
    return f'<origin xyz="{_fmt(centre)}" rpy="0 0 0"/><geometry><box size="{_fmt(size)}"/></geometry>'


def _sphere(centre: Vec3, radius: float) -> str:
    return f'<origin xyz="{_fmt(centre)}" rpy="0 0 0"/><geometry><sphere radius="{radius:.6g}"/></geometry>'


def _box_link(name: str, mass: float, centre: Vec3, size: Vec3, collide: bool) -> _Link:
    link = _Link(name, mass, centre, box_inertia(mass, size), visuals=[_box(centre, size)])
    if collide:
        link.collisions.append(_box(centre, size))
    return link


_AXES = {"yaw": (0, 0, 1), "roll": (1, 0, 0), "pitch": (0, 1, 0), "knee": (0, 1, 0), "elbow": (0, 1, 0)}
_LIMITS = {"knee": (-0.2, 2.8), "elbow": (-2.8, 0.2)}


def _axis(joint_name: str) -> Vec3:
    for key, axis in _AXES.items():
        if joint_name.endswith(key):
            return axis
    raise ValueError(f"no axis for joint {joint_name}")


def _joint_xml(name: str, parent: str, child: str, origin: Vec3) -> str:
    joint = next(j for j in JOINTS if j.name == name)
    lower, upper = next((v for k, v in _LIMITS.items() if name.endswith(k)), (-np.pi, np.pi))
    return (f'  <joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{_fmt(origin)}" rpy="0 0 0"/><axis xyz="{_fmt(_axis(name))}"/>'
            f'<limit lower="{lower:.6g}" upper="{upper:.6g}" effort="{joint.stall_torque_nm:.6g}" '
            f'velocity="{SERVO_SPEED_RAD_S[joint.servo]:.6g}"/><dynamics damping="0" friction="0"/></joint>')


def sole_sphere_centres(cfg: RobotModelConfig, side: str) -> list[Vec3]:
    """The four sole spheres' centres in the foot (ankle-roll) frame; they touch z = −ankle_to_sole."""
    s = 1.0 if side == "left" else -1.0
    fx, fy, _ = cfg.foot_size
    ox, oy, _ = cfg.foot_offset
    r = cfg.sole_sphere_radius
    z = -cfg.ankle_to_sole + r
    return [(ox + sx * (fx / 2 - r), s * oy + sy * (fy / 2 - r), z) for sx in (-1, 1) for sy in (-1, 1)]


def build_urdf(cfg: RobotModelConfig | None = None) -> str:
    """Return the URDF text of the robot for `cfg` (links named after their joint, base link `trunk`)."""
    cfg = cfg or RobotModelConfig()
    links: list[_Link] = []
    joints: list[str] = []
    trunk = _box_link("trunk", cfg.mass("trunk"), cfg.trunk_box_centre, cfg.trunk_size, True)
    trunk.com = cfg.trunk_com
    links.append(trunk)

    for side, s in (("left", 1.0), ("right", -1.0)):
        hx, hy, hz = cfg.hip_yaw_offset
        chain = [  # (joint, parent, origin, link mass kind, box centre, box size, collide)
            ("hip_yaw", "trunk", (hx, s * hy, hz), "hip_yaw", (0, 0, -0.02), (0.04, 0.04, 0.04), False),
            ("hip_roll", "hip_yaw", (0, 0, -cfg.hip_roll_drop), "hip_roll", (0, 0, 0), (0.06, 0.05, 0.05),
             False),
            ("hip_pitch", "hip_roll", (0, 0, 0), "thigh", (0, 0, -cfg.thigh_length / 2),
             (0.05, 0.05, cfg.thigh_length), True),
            ("knee", "hip_pitch", (0, 0, -cfg.thigh_length), "shank", (0, 0, -cfg.shank_length / 2),
             (0.05, 0.05, cfg.shank_length), True),
            ("ankle_pitch", "knee", (0, 0, -cfg.shank_length), "ankle", (0, 0, 0), (0.06, 0.05, 0.05),
             False),
        ]
        for joint, parent, origin, kind, centre, size, collide in chain:
            parent_name = "trunk" if parent == "trunk" else f"{side}_{parent}"
            links.append(_box_link(f"{side}_{joint}", cfg.mass(kind), centre, size, collide))
            joints.append(_joint_xml(f"{side}_{joint}", parent_name, f"{side}_{joint}", origin))
        fx, fy, fz = cfg.foot_size
        ox, oy, _ = cfg.foot_offset
        foot_centre = (ox, s * oy, -cfg.ankle_to_sole + fz / 2)
        foot = _Link(f"{side}_ankle_roll", cfg.mass("foot"), foot_centre, box_inertia(cfg.mass("foot"),
                     cfg.foot_size), visuals=[_box(foot_centre, cfg.foot_size)])
        foot.collisions = [_sphere(c, cfg.sole_sphere_radius) for c in sole_sphere_centres(cfg, side)]
        links.append(foot)
        joints.append(_joint_xml(f"{side}_ankle_roll", f"{side}_ankle_pitch", f"{side}_ankle_roll",
                                 (0, 0, 0)))

        sx, sy, sz = cfg.shoulder_offset
        ua, la = cfg.upper_arm_length, cfg.lower_arm_length
        arm = [
            ("shoulder_pitch", "trunk", (sx, s * sy, sz), "shoulder", (0, 0, 0), (0.03, 0.03, 0.03), False),
            ("shoulder_roll", "shoulder_pitch", (0, 0, 0), "upper_arm", (0, 0, -ua / 2), (0.04, 0.04, ua),
             True),
            ("elbow", "shoulder_roll", (0, 0, -ua), "lower_arm", (0, 0, -la / 2), (0.04, 0.04, la), True),
        ]
        for joint, parent, origin, kind, centre, size, collide in arm:
            parent_name = "trunk" if parent == "trunk" else f"{side}_{parent}"
            links.append(_box_link(f"{side}_{joint}", cfg.mass(kind), centre, size, collide))
            joints.append(_joint_xml(f"{side}_{joint}", parent_name, f"{side}_{joint}", origin))

    links.append(_box_link("neck_yaw", cfg.mass("neck"), (0, 0, cfg.head_pitch_offset / 2),
                           (0.04, 0.04, cfg.head_pitch_offset), False))
    joints.append(_joint_xml("neck_yaw", "trunk", "neck_yaw", cfg.neck_offset))
    centre = (0.0, 0.0, cfg.head_radius + 0.03)
    m = cfg.mass("head")
    head = _Link("head_pitch", m, centre, (0.4 * m * cfg.head_radius ** 2,) * 3,
                 visuals=[_sphere(centre, cfg.head_radius)], collisions=[_sphere(centre, cfg.head_radius)])
    links.append(head)
    joints.append(_joint_xml("head_pitch", "neck_yaw", "head_pitch", (0, 0, cfg.head_pitch_offset)))

    # URDF joint order is the order PyBullet numbers them; keep `joints.JOINTS` order for readability.
    by_name = {j.split('"')[1]: j for j in joints}
    assert set(by_name) == set(JOINT_NAMES), set(by_name) ^ set(JOINT_NAMES)
    body = "\n".join([l.xml() for l in links] + [by_name[n] for n in JOINT_NAMES])
    return f'<?xml version="1.0"?>\n<robot name={quoteattr("igus_hop")}>\n{body}\n</robot>\n'
