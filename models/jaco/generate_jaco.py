"""Generate ``j2s7s300.urdf``, our primitive-geometry model of the Kinova JACO2 7-DOF arm.

(Its visual capsules are coarse meshes written next to it, in ``meshes/``.)

Every number of the model lives once, in the parameter table below (see README.md for where each
one comes from). Run ``python models/jaco/generate_jaco.py`` to rewrite the URDF next to this
script, or ``--check`` to fail when the checked-in URDF differs from what the table generates.
"""

from __future__ import annotations

import argparse
import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

Vec3 = tuple[float, float, float]

ROBOT_NAME = "j2s7s300"
PREFIX = f"{ROBOT_NAME}_"
URDF_PATH = Path(__file__).with_name(f"{ROBOT_NAME}.urdf")
#: The visual capsules' meshes (see _capsule_obj), next to the URDF.
MESH_DIR = Path(__file__).with_name("meshes")
#: Tessellation of a visual capsule: segments around its axis, rings per hemisphere. Drake's
#: own Capsule is 50 x 50 (~5000 triangles); the camera renders in software (llvmpipe), where
#: the arm's 12 capsules at that resolution cost more than the rest of the scene. 16 x 4 is
#: 288 triangles (32 of them degenerate at the poles); its silhouette is within 2% of the radius.
CAPSULE_SEGMENTS, CAPSULE_RINGS = 16, 4
DRAKE_NS = "http://drake.mit.edu"
PI = math.pi


@dataclass(frozen=True)
class Segment:
    """A cylinder or capsule whose axis runs from the link origin to ``to``.

    ``to`` is a point in the link frame, or the (short) name of a child joint whose origin ends
    the segment, so that joint offsets are written only once.
    """

    kind: str  # "cylinder" | "capsule"
    radius: float
    to: str | Vec3


@dataclass(frozen=True)
class Link:
    name: str
    mass: float
    shape: Segment | None = None  # None: a massless frame
    material: str = "jaco_dark_grey"


@dataclass(frozen=True)
class Limits:
    effort: float  # N*m
    velocity: float  # rad/s
    lower: float | None = None  # rad; None for continuous joints
    upper: float | None = None


@dataclass(frozen=True)
class Joint:
    """A joint and the link it carries (its child). The joint axis is always +z of the child."""

    name: str
    kind: str  # "revolute" | "continuous" | "fixed"
    parent: str
    xyz: Vec3
    rpy: Vec3
    limits: Limits | None
    child: Link


# --- Vector helpers (plain Python keeps the generator dependency-free).

def _scale(a: Vec3, s: float) -> Vec3:
    return (a[0] * s, a[1] * s, a[2] * s)


def _add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(a: Vec3) -> float:
    return math.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)


def _unit(a: Vec3) -> Vec3:
    return _scale(a, 1.0 / _norm(a))


def _clean(angle: float) -> float:
    """Snaps an angle to a multiple of pi/2 when within 1e-12 of one, else rounds it to 1e-12,
    so that the output does not depend on the last bit of the platform's trigonometry."""
    quarter_turns = round(angle / (PI / 2))
    if abs(angle - quarter_turns * PI / 2) < 1e-12:
        return quarter_turns * PI / 2 + 0.0
    return round(angle, 12) + 0.0


def _rpy_from_axes(x: Vec3, y: Vec3, z: Vec3) -> Vec3:
    """URDF roll-pitch-yaw of the rotation whose columns are the unit vectors x, y, z."""
    roll = math.atan2(y[2], z[2])
    pitch = math.atan2(-x[2], math.hypot(x[0], x[1]))
    yaw = math.atan2(x[1], x[0])
    return (_clean(roll), _clean(pitch), _clean(yaw))


def _rpy_z_along(d: Vec3) -> Vec3:
    """URDF roll-pitch-yaw (yaw = 0) of a frame whose +z points along d."""
    roll = math.atan2(-d[1], math.hypot(d[0], d[2]))
    pitch = math.atan2(d[0], d[2])
    return (_clean(roll), _clean(pitch), 0.0)


# --- Fingers: our own geometry around Kinova's three finger mounts.

FINGER_SPLAY = 0.8  # rad the open (q = 0) proximal phalanx leans outward from the hand's axis
FINGER_TIP_BEND = 0.6  # rad the fingertip bends back toward the axis (open tips lean out 0.2 rad)
FINGER_LENGTH = 0.044  # m, finger pivot to the fingertip joint
FINGER_TIP_LENGTH = 0.04  # m
FINGER_LIMITS = Limits(effort=2.0, velocity=1.0, lower=0.0, upper=1.51)


def _finger_rpy(mount: Vec3) -> Vec3:
    """Orientation of a finger frame at ``mount`` (in link_7) so that +q closes the finger.

    The finger extends along its +x, its joint axis +z is tangent to the hand, and +y faces the
    hand's axis; link_7's -z is the approach direction (out of the palm).
    """
    outward = _unit((mount[0], mount[1], 0.0))
    approach = (0.0, 0.0, -1.0)
    x = _add(_scale(approach, math.cos(FINGER_SPLAY)), _scale(outward, math.sin(FINGER_SPLAY)))
    z = _cross((0.0, 0.0, 1.0), outward)
    return _rpy_from_axes(x, _cross(z, x), z)


def _finger(number: int, mount: Vec3) -> tuple[Joint, Joint]:
    finger = f"link_finger_{number}"
    tip = f"joint_finger_tip_{number}"
    return (
        Joint(f"joint_finger_{number}", "revolute", "link_7", mount, _finger_rpy(mount),
              FINGER_LIMITS,
              Link(finger, 0.01, Segment("capsule", 0.009, to=tip), "jaco_light_grey")),
        Joint(tip, "fixed", finger, (FINGER_LENGTH, 0.0, 0.0), (0.0, 0.0, FINGER_TIP_BEND), None,
              Link(f"link_finger_tip_{number}", 0.01,
                   Segment("capsule", 0.008, to=(FINGER_TIP_LENGTH, 0.0, 0.0)),
                   "jaco_light_grey")),
    )


# --- The parameter table.

SHOULDER_VELOCITY = math.radians(36.0)  # joints 1-4
WRIST_VELOCITY = math.radians(48.0)  # joints 5-7

MATERIALS = {
    "jaco_dark_grey": (0.15, 0.15, 0.15, 1.0),
    "jaco_light_grey": (0.6, 0.6, 0.6, 1.0),
}

BASE = Link("link_base", 0.46784, Segment("cylinder", 0.05, to="joint_1"))

JOINTS: tuple[Joint, ...] = (
    Joint("joint_1", "continuous", "link_base", (0.0, 0.0, 0.15675), (0.0, PI, 0.0),
          Limits(40.0, SHOULDER_VELOCITY),
          Link("link_1", 0.7477, Segment("capsule", 0.045, to="joint_2"))),
    Joint("joint_2", "revolute", "link_1", (0.0, 0.0016, -0.11875), (-PI / 2, 0.0, PI),
          Limits(80.0, SHOULDER_VELOCITY, math.radians(47.0), math.radians(313.0)),
          Link("link_2", 0.8447, Segment("capsule", 0.045, to="joint_3"))),
    Joint("joint_3", "continuous", "link_2", (0.0, -0.205, 0.0), (-PI / 2, 0.0, 0.0),
          Limits(40.0, SHOULDER_VELOCITY),
          Link("link_3", 0.8447, Segment("capsule", 0.04, to="joint_4"))),
    Joint("joint_4", "revolute", "link_3", (0.0, 0.0, -0.205), (PI / 2, 0.0, PI),
          Limits(40.0, SHOULDER_VELOCITY, math.radians(30.0), math.radians(330.0)),
          Link("link_4", 0.6763, Segment("capsule", 0.04, to="joint_5"))),
    Joint("joint_5", "continuous", "link_4", (0.0, 0.2073, -0.0114), (-PI / 2, 0.0, PI),
          Limits(20.0, WRIST_VELOCITY),
          Link("link_5", 0.463, Segment("capsule", 0.035, to="joint_6"))),
    Joint("joint_6", "revolute", "link_5", (0.0, 0.0, -0.10375), (PI / 2, 0.0, PI),
          Limits(20.0, WRIST_VELOCITY, math.radians(65.0), math.radians(295.0)),
          Link("link_6", 0.463, Segment("capsule", 0.035, to="joint_7"))),
    # The hand's body ends at the palm, level with the finger pivots.
    Joint("joint_7", "continuous", "link_6", (0.0, 0.10375, 0.0), (-PI / 2, 0.0, PI),
          Limits(20.0, WRIST_VELOCITY),
          Link("link_7", 0.727, Segment("cylinder", 0.04, to=(0.0, 0.0, -0.115)))),
    Joint("joint_end_effector", "fixed", "link_7", (0.0, 0.0, -0.16), (PI, 0.0, PI / 2), None,
          Link("end_effector", 0.0)),
    *_finger(1, (0.00279, 0.03126, -0.11467)),
    *_finger(2, (0.02226, -0.02707, -0.11482)),
    *_finger(3, (-0.02226, -0.02707, -0.11482)),
)


# --- Geometry and inertia of a segment.

def _segment_end(link: Link) -> Vec3:
    to = link.shape.to
    if not isinstance(to, str):
        return to
    (joint,) = [j for j in JOINTS if j.name == to and j.parent == link.name]
    return joint.xyz


def _principal_inertia(shape: Segment, mass: float, length: float) -> tuple[float, float]:
    """(transverse, axial) moments of a uniform solid about its centroid."""
    r = shape.radius
    if shape.kind == "cylinder":
        return mass * (3 * r**2 + length**2) / 12, mass * r**2 / 2
    # Capsule: a cylinder of ``length`` plus two hemispheres, split by volume.
    m_cyl = mass * length / (length + 4 * r / 3)
    m_caps = mass - m_cyl
    transverse = (m_cyl * (length**2 / 12 + r**2 / 4)
                  + m_caps * (2 * r**2 / 5 + length**2 / 4 + 3 * length * r / 8))
    axial = m_cyl * r**2 / 2 + m_caps * 2 * r**2 / 5
    return transverse, axial


# --- XML writing.

def _fmt(x: float) -> str:
    return str(int(x)) if x == int(x) else repr(x)


def _fmt_inertia(x: float) -> str:
    return _fmt(float(f"{x:.10g}"))


def _fmt_vec(v: tuple[float, ...]) -> str:
    return " ".join(_fmt(x + 0.0) for x in v)


def _sub_element(parent: ET.Element, tag: str, **attrib: str) -> ET.Element:
    return ET.SubElement(parent, tag, attrib)


def _origin(parent: ET.Element, xyz: Vec3, rpy: Vec3) -> None:
    _sub_element(parent, "origin", xyz=_fmt_vec(xyz), rpy=_fmt_vec(rpy))


def _capsule_mesh_name(radius: float, length: float) -> str:
    return f"capsule_r{radius:.4f}_l{length:.5f}.obj"


def _capsule_obj(radius: float, length: float, segments: int = CAPSULE_SEGMENTS,
                 rings: int = CAPSULE_RINGS) -> str:
    """OBJ text of a capsule along z, centred at the origin (Drake's Capsule), smooth normals."""
    half = 0.5 * length
    rows = ([(0.5 * PI * k / rings, half) for k in range(rings + 1)]
            + [(0.5 * PI * (1 + k / rings), -half) for k in range(rings + 1)])
    lines = [f"# Generated by {Path(__file__).name}: capsule r {_fmt(radius)} l {_fmt(length)}, "
             f"{segments} x {rings}; do not edit."]
    normals = []
    for polar, z in rows:
        for j in range(segments):
            azimuth = 2 * PI * j / segments
            n = (math.sin(polar) * math.cos(azimuth), math.sin(polar) * math.sin(azimuth),
                 math.cos(polar))
            normals.append(n)
            lines.append(f"v {radius * n[0]:.6f} {radius * n[1]:.6f} {z + radius * n[2]:.6f}")
    lines += [f"vn {n[0]:.6f} {n[1]:.6f} {n[2]:.6f}" for n in normals]
    for r in range(len(rows) - 1):
        for j in range(segments):
            a, b = r * segments + j + 1, (r + 1) * segments + j + 1
            a2, b2 = r * segments + (j + 1) % segments + 1, (r + 1) * segments + (j + 1) % segments + 1
            lines.append(f"f {a}//{a} {b}//{b} {b2}//{b2}")
            lines.append(f"f {a}//{a} {b2}//{b2} {a2}//{a2}")
    return "\n".join(lines) + "\n"


def _geometry(parent: ET.Element, shape: Segment, length: float, visual: bool = False) -> None:
    geometry = _sub_element(parent, "geometry")
    if visual and shape.kind == "capsule":
        # Visuals (what cameras and Meshcat see) use a coarse mesh; collision keeps the capsule.
        _sub_element(geometry, "mesh",
                     filename=f"{MESH_DIR.name}/{_capsule_mesh_name(shape.radius, length)}")
        return
    tag = "cylinder" if shape.kind == "cylinder" else f"{{{DRAKE_NS}}}capsule"
    _sub_element(geometry, tag, radius=_fmt(shape.radius), length=_fmt(length))


def generate_meshes() -> dict[str, str]:
    """File name -> OBJ text of every visual capsule's mesh."""
    meshes = {}
    for link in [BASE] + [joint.child for joint in JOINTS]:
        if link.shape is not None and link.shape.kind == "capsule":
            length = _norm(_segment_end(link))
            meshes[_capsule_mesh_name(link.shape.radius, length)] = _capsule_obj(
                link.shape.radius, length)
    return meshes


def _link_element(robot: ET.Element, link: Link) -> None:
    element = _sub_element(robot, "link", name=PREFIX + link.name)
    if link.shape is None:
        return
    end = _segment_end(link)
    length = _norm(end)
    centre = _scale(end, 0.5)
    rpy = _rpy_z_along(end)
    transverse, axial = _principal_inertia(link.shape, link.mass, length)
    inertial = _sub_element(element, "inertial")
    _origin(inertial, centre, rpy)
    _sub_element(inertial, "mass", value=_fmt(link.mass))
    _sub_element(inertial, "inertia", ixx=_fmt_inertia(transverse), ixy="0", ixz="0",
                 iyy=_fmt_inertia(transverse), iyz="0", izz=_fmt_inertia(axial))
    for tag in ("visual", "collision"):
        shape_element = _sub_element(element, tag)
        _origin(shape_element, centre, rpy)
        _geometry(shape_element, link.shape, length, visual=tag == "visual")
        if tag == "visual":
            _sub_element(shape_element, "material", name=link.material)


def _joint_element(robot: ET.Element, joint: Joint) -> None:
    element = _sub_element(robot, "joint", name=PREFIX + joint.name, type=joint.kind)
    _sub_element(element, "parent", link=PREFIX + joint.parent)
    _sub_element(element, "child", link=PREFIX + joint.child.name)
    _origin(element, joint.xyz, joint.rpy)
    if joint.limits is None:
        return
    _sub_element(element, "axis", xyz="0 0 1")
    limit = {"effort": _fmt(joint.limits.effort), "velocity": _fmt(joint.limits.velocity)}
    if joint.limits.lower is not None:
        limit.update(lower=_fmt(joint.limits.lower), upper=_fmt(joint.limits.upper))
    _sub_element(element, "limit", **limit)


def _transmission_element(robot: ET.Element, joint: Joint) -> None:
    name = PREFIX + joint.name
    element = _sub_element(robot, "transmission", name=f"{name}_transmission")
    _sub_element(element, "type").text = "transmission_interface/SimpleTransmission"
    _sub_element(element, "joint", name=name)
    _sub_element(element, "actuator", name=f"{name}_actuator")


def _collision_filter_element(robot: ET.Element, links: list[Link]) -> None:
    group = f"{PREFIX}all_links"
    element = _sub_element(robot, f"{{{DRAKE_NS}}}collision_filter_group", name=group)
    for link in links:
        if link.shape is not None:
            _sub_element(element, f"{{{DRAKE_NS}}}member", link=PREFIX + link.name)
    _sub_element(element, f"{{{DRAKE_NS}}}ignored_collision_filter_group", name=group)


def generate_urdf() -> str:
    """The URDF text the parameter table describes."""
    ET.register_namespace("drake", DRAKE_NS)
    robot = ET.Element("robot", name=ROBOT_NAME)
    robot.append(ET.Comment(f" Generated by {Path(__file__).name} from its table; do not edit. "))
    for name, rgba in MATERIALS.items():
        _sub_element(_sub_element(robot, "material", name=name), "color", rgba=_fmt_vec(rgba))
    links = [BASE] + [joint.child for joint in JOINTS]
    for link in links:
        _link_element(robot, link)
    for joint in JOINTS:
        _joint_element(robot, joint)
    for joint in JOINTS:
        if joint.kind != "fixed":
            _transmission_element(robot, joint)
    _collision_filter_element(robot, links)
    ET.indent(robot, space="  ")
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help=f"exit non-zero if {URDF_PATH.name} is not what the table generates")
    args = parser.parse_args(argv)
    files = {URDF_PATH: generate_urdf()}
    files.update({MESH_DIR / name: text for name, text in generate_meshes().items()})
    if args.check:
        stale = [p for p, text in files.items()
                 if not p.exists() or p.read_text(encoding="utf-8") != text]
        if stale:
            for path in stale:
                print(f"{path} differs from the parameter table; regenerate it by running "
                      f"{Path(__file__).name} without --check.", file=sys.stderr)
            return 1
        print(f"{URDF_PATH.name} and its meshes are up to date.")
        return 0
    MESH_DIR.mkdir(exist_ok=True)
    for path, text in files.items():
        path.write_text(text, encoding="utf-8")
    print(f"Wrote {URDF_PATH} and {len(files) - 1} meshes in {MESH_DIR}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
