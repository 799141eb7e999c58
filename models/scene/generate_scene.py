#!/usr/bin/env python3
"""Generate the tabletop scene models of drake-sa from one table of parameters.

Writes, next to this script:

- ``markers/tag36h11_<id>.png``: AprilTag tag36h11 texture (OpenCV), with a
  white quiet zone, upscaled with nearest-neighbour so cells stay crisp; grey
  in three channels, since Drake's GL renderer draws a one-channel texture
  plain white (VTK draws both alike);
- ``markers/tag36h11_<id>.obj`` / ``.mtl``: a flat textured square in its own
  x-y plane (normal +z, units metres) whose black square has the side given
  in the parameter table;
- ``table.sdf``: the table, model frame at the centre of the top's upper
  surface, with the table markers;
- ``objects/<name>.sdf``: one everyday object per file, model frame at the
  centre of its bottom face, with its marker on the top face;
- ``markers.csv``: every marker as a machine-readable row (id, model, frame,
  size_m), read by ``drake_sa.gaze.fiducials``;
- ``README.md``: what is here, with its tables generated from the parameters.

Every number lives in the parameter section below. Run without arguments to
(re)write the files; run with ``--check`` to verify that the checked-in files
are what this script generates (exit status 1 and a list of the differences
otherwise). PNGs are compared by pixels, since PNG encoders may legitimately
produce different bytes for the same image on another build of OpenCV.
"""

from __future__ import annotations

import argparse
import math
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence, Union

import cv2
import numpy as np

# ---------------------------------------------------------------------------
# Parameters (every number of the scene has its one home here).
# ---------------------------------------------------------------------------

PACKAGE = "drake_sa_models"
SCENE_DIR = Path(__file__).resolve().parent
PACKAGE_SUBDIR = "scene"  # This folder, relative to models/package.xml.

TAG_FAMILY = "tag36h11"
TAG_DICTIONARY = cv2.aruco.DICT_APRILTAG_36h11
TAG_DATA_CELLS = 6  # tag36h11: 6 x 6 data cells ...
TAG_BORDER_CELLS = 1  # ... inside a one-cell black border.
QUIET_ZONE_CELLS = 1  # White margin around the black square, in cells.
PIXELS_PER_CELL = 20  # Texture resolution.
MARKER_LIFT = 0.0005  # m, markers float above their surface (z-fighting).

MU_DYNAMIC = 0.5
MU_STATIC = 0.6
# Tiny collision spheres on each object's bottom face (box corners, cylinder
# rim), flush with it: Drake's point contact gives a flat face on the table
# one contact point, on which a box (the phone) sinks; the feet make resting
# robust even at 10 ms time steps. Not counted in the inertia.
FOOT_RADIUS = 0.001
CYLINDER_FEET = 6


@dataclass(frozen=True)
class Rgba:
    r: float
    g: float
    b: float
    a: float = 1.0


@dataclass(frozen=True)
class Cylinder:
    """A cylinder along z."""

    radius: float
    length: float


@dataclass(frozen=True)
class Box:
    """A box with sides along x, y, z."""

    x: float
    y: float
    z: float


@dataclass(frozen=True)
class Sphere:
    radius: float


Shape = Union[Cylinder, Box]


@dataclass(frozen=True)
class Marker:
    """An AprilTag; ``size`` is the side of its black square in metres."""

    id: int
    size: float


@dataclass(frozen=True)
class TableMarker:
    """A marker lying on the table top, centred at (x, y) of the table."""

    marker: Marker
    x: float
    y: float


@dataclass(frozen=True)
class SideHandle:
    """A box handle on the +x side of a cylindrical body."""

    depth: float  # Along x, away from the body.
    width: float  # Along y.
    height: float  # Along z.
    centre_height: float  # z of its centre above the bottom face.
    embed: float  # How far it sinks into the body (so it touches it).


@dataclass(frozen=True)
class SceneObject:
    """An upright object; model frame at the centre of its bottom face."""

    name: str
    shape: Shape
    mass: float  # kg, the whole object (uniform density).
    colour: Rgba
    marker: Marker
    handle: SideHandle | None = None


@dataclass(frozen=True)
class Table:
    """A four-legged table; model frame at the centre of the top surface."""

    top: Box
    height: float  # From the floor to the upper surface of the top.
    leg_side: float  # Legs are square posts.
    leg_inset: float  # From the top's edges to the legs' outer faces.
    density: float  # kg/m^3 (wood).
    top_colour: Rgba
    leg_colour: Rgba
    markers: tuple[TableMarker, ...]


_TABLE_MARKER_SIZE = 0.08
TABLE = Table(
    top=Box(0.80, 1.20, 0.04),
    height=0.74,
    leg_side=0.05,
    leg_inset=0.03,
    density=600.0,
    top_colour=Rgba(0.82, 0.68, 0.49),
    leg_colour=Rgba(0.62, 0.47, 0.31),
    # A 2 x 3 grid along the two long (y) edges: clear of the object region
    # (x in [-0.25, 0.20], y in [-0.35, 0.35]) and inside the top.
    markers=tuple(
        TableMarker(Marker(marker_id, _TABLE_MARKER_SIZE), x, y)
        for marker_id, (x, y) in enumerate(
            [(-0.32, -0.51), (0.0, -0.51), (0.32, -0.51),
             (-0.32, 0.51), (0.0, 0.51), (0.32, 0.51)]
        )
    ),
)

OBJECTS: tuple[SceneObject, ...] = (
    SceneObject("jar", Cylinder(0.040, 0.13), 0.40,
                Rgba(0.90, 0.62, 0.20), Marker(10, 0.05)),
    SceneObject("phone", Box(0.075, 0.150, 0.012), 0.18,
                Rgba(0.20, 0.22, 0.28), Marker(11, 0.05)),
    SceneObject("pitcher", Cylinder(0.060, 0.20), 0.60,
                Rgba(0.25, 0.50, 0.85), Marker(12, 0.06),
                handle=SideHandle(depth=0.030, width=0.020, height=0.12,
                                  centre_height=0.11, embed=0.003)),
    SceneObject("cup", Cylinder(0.040, 0.10), 0.25,
                Rgba(0.85, 0.25, 0.25), Marker(13, 0.05)),
    SceneObject("bowl", Cylinder(0.080, 0.06), 0.30,
                Rgba(0.35, 0.70, 0.40), Marker(14, 0.06)),
)

# ---------------------------------------------------------------------------
# Geometry and inertia.
# ---------------------------------------------------------------------------

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Part:
    """A named solid piece of a body, centred at ``xyz`` of the body frame."""

    name: str
    shape: Shape | Sphere
    xyz: Vec3


def shape_height(shape: Shape) -> float:
    return shape.length if isinstance(shape, Cylinder) else shape.z


def shape_volume(shape: Shape) -> float:
    if isinstance(shape, Cylinder):
        return math.pi * shape.radius ** 2 * shape.length
    return shape.x * shape.y * shape.z


def shape_unit_inertia(shape: Shape) -> np.ndarray:
    """Rotational inertia per unit mass of a uniform solid about its centre."""
    if isinstance(shape, Cylinder):
        r2, h2 = shape.radius ** 2, shape.length ** 2
        return np.diag([(3 * r2 + h2) / 12, (3 * r2 + h2) / 12, r2 / 2])
    x2, y2, z2 = shape.x ** 2, shape.y ** 2, shape.z ** 2
    return np.diag([y2 + z2, x2 + z2, x2 + y2]) / 12


@dataclass(frozen=True)
class MassProperties:
    mass: float
    com: np.ndarray  # In the body frame.
    inertia: np.ndarray  # About the centre of mass, body-frame axes.


def uniform_mass_properties(parts: Sequence[Part],
                            mass: float) -> MassProperties:
    """Mass properties of parts of one uniform density summing to ``mass``.

    Overlaps between parts are counted twice (they are tiny here).
    """
    volumes = np.array([shape_volume(p.shape) for p in parts])
    masses = mass * volumes / volumes.sum()
    centres = np.array([p.xyz for p in parts], dtype=float)
    com = masses @ centres / mass
    inertia = np.zeros((3, 3))
    for part, m, centre in zip(parts, masses, centres):
        d = centre - com
        inertia += m * shape_unit_inertia(part.shape)
        inertia += m * (d @ d * np.eye(3) - np.outer(d, d))
    return MassProperties(mass, com, inertia)


def object_parts(obj: SceneObject) -> list[Part]:
    """The solid pieces of an object; the first is its ``main`` shape."""
    parts = [Part("main", obj.shape, (0.0, 0.0, shape_height(obj.shape) / 2))]
    if obj.handle is not None:
        parts.append(handle_part(obj.shape, obj.handle))
    return parts


def foot_parts(shape: Shape) -> list[Part]:
    """Contact feet flush with the bottom face, just inside its outline."""
    r = FOOT_RADIUS
    if isinstance(shape, Box):
        x, y = shape.x / 2 - r, shape.y / 2 - r
        xys = [(x, y), (-x, y), (-x, -y), (x, -y)]
    else:
        rim = shape.radius - r
        angles = [2 * math.pi * k / CYLINDER_FEET
                  for k in range(CYLINDER_FEET)]
        xys = [(rim * math.cos(a), rim * math.sin(a)) for a in angles]
    return [Part(f"foot_{i + 1}", Sphere(r), (x, y, r))
            for i, (x, y) in enumerate(xys)]


def handle_part(body: Shape, handle: SideHandle) -> Part:
    if not isinstance(body, Cylinder):
        raise ValueError("a side handle needs a cylindrical body")
    x = body.radius + handle.depth / 2 - handle.embed
    return Part("handle", Box(handle.depth, handle.width, handle.height),
                (x, 0.0, handle.centre_height))


def table_mass(table: Table) -> float:
    return table.density * sum(shape_volume(p.shape)
                               for p in table_parts(table))


def table_parts(table: Table) -> list[Part]:
    """Top and legs of the table, in the table (model) frame."""
    top = Part("top", table.top, (0.0, 0.0, -table.top.z / 2))
    leg_length = table.height - table.top.z
    leg = Box(table.leg_side, table.leg_side, leg_length)
    leg_x = table.top.x / 2 - table.leg_inset - table.leg_side / 2
    leg_y = table.top.y / 2 - table.leg_inset - table.leg_side / 2
    leg_z = -table.top.z - leg_length / 2
    corners = [(1, 1), (-1, 1), (-1, -1), (1, -1)]
    legs = [Part(f"leg_{i + 1}", leg, (sx * leg_x, sy * leg_y, leg_z))
            for i, (sx, sy) in enumerate(corners)]
    return [top] + legs


# ---------------------------------------------------------------------------
# Marker artefacts (PNG, OBJ, MTL).
# ---------------------------------------------------------------------------

def marker_stem(marker: Marker) -> str:
    return f"{TAG_FAMILY}_{marker.id:02d}"


def marker_uri(marker: Marker) -> str:
    return (f"package://{PACKAGE}/{PACKAGE_SUBDIR}/markers/"
            f"{marker_stem(marker)}.obj")


def black_square_cells() -> int:
    return TAG_DATA_CELLS + 2 * TAG_BORDER_CELLS


def texture_cells() -> int:
    return black_square_cells() + 2 * QUIET_ZONE_CELLS


def marker_image(marker: Marker) -> np.ndarray:
    """Grayscale texture: the tag, its quiet zone, crisp upscaled cells."""
    dictionary = cv2.aruco.getPredefinedDictionary(TAG_DICTIONARY)
    cells = cv2.aruco.generateImageMarker(
        dictionary, marker.id, black_square_cells(),
        borderBits=TAG_BORDER_CELLS)
    q = QUIET_ZONE_CELLS
    padded = cv2.copyMakeBorder(cells, q, q, q, q, cv2.BORDER_CONSTANT,
                                value=255)
    side = texture_cells() * PIXELS_PER_CELL
    return cv2.resize(padded, (side, side), interpolation=cv2.INTER_NEAREST)


def encode_png(image: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return data.tobytes()


def marker_half_extent(marker: Marker) -> float:
    """Half the side of the whole textured square (tag + quiet zone)."""
    return marker.size * texture_cells() / black_square_cells() / 2


def marker_obj(marker: Marker) -> str:
    """A square in the x-y plane, normal +z, the PNG's top towards +y.

    UV (0, 0) is the PNG's bottom-left corner, so a camera looking down
    along -z with image-up along +y sees the tag as the PNG shows it.
    """
    h = marker_half_extent(marker)
    stem = marker_stem(marker)
    corners = [(-h, -h, 0, 0), (h, -h, 1, 0), (h, h, 1, 1), (-h, h, 0, 1)]
    lines = [
        f"# {TAG_FAMILY} id {marker.id}: black square {fmt(marker.size)} m,"
        f" whole square {fmt(2 * h)} m. Generated by generate_scene.py.",
        f"mtllib {stem}.mtl",
        f"o {stem}",
    ]
    lines += [f"v {fmt(x)} {fmt(y)} 0" for x, y, _, _ in corners]
    lines += [f"vt {u} {v}" for _, _, u, v in corners]
    lines += ["vn 0 0 1", f"usemtl {stem}",
              "f 1/1/1 2/2/1 3/3/1", "f 1/1/1 3/3/1 4/4/1"]
    return "\n".join(lines) + "\n"


def marker_mtl(marker: Marker) -> str:
    stem = marker_stem(marker)
    return "\n".join([
        "# Generated by generate_scene.py.",
        f"newmtl {stem}",
        "Ka 1 1 1",
        "Kd 1 1 1",
        "Ks 0 0 0",
        "d 1",
        "illum 1",
        f"map_Kd {stem}.png",
    ]) + "\n"


# ---------------------------------------------------------------------------
# SDFormat.
# ---------------------------------------------------------------------------

DRAKE_NS = "http://drake.mit.edu"
ET.register_namespace("drake", DRAKE_NS)
GENERATED_NOTE = " Generated by models/scene/generate_scene.py; do not edit. "


def fmt(value: float) -> str:
    """Shortest stable text for a number (no '-0', and round-off below 1e-12 m is 0, so the
    files do not depend on the summation order of the numpy at hand)."""
    text = f"{0.0 if abs(value) < 1e-12 else value:.9g}"
    return "0" if text in ("-0", "0") else text


def fmt_all(values: Iterable[float]) -> str:
    return " ".join(fmt(v) for v in values)


def sub(parent: ET.Element, tag: str, text: str | None = None,
        **attrib: str) -> ET.Element:
    element = ET.SubElement(parent, tag, attrib)
    if text is not None:
        element.text = text
    return element


def add_pose(parent: ET.Element, xyz: Sequence[float],
             yaw: float = 0.0) -> None:
    sub(parent, "pose", fmt_all([*xyz, 0.0, 0.0, yaw]))


def add_shape(parent: ET.Element, shape: Shape | Sphere) -> None:
    geometry = sub(parent, "geometry")
    if isinstance(shape, Sphere):
        sub(sub(geometry, "sphere"), "radius", fmt(shape.radius))
    elif isinstance(shape, Cylinder):
        cylinder = sub(geometry, "cylinder")
        sub(cylinder, "radius", fmt(shape.radius))
        sub(cylinder, "length", fmt(shape.length))
    else:
        sub(sub(geometry, "box"), "size", fmt_all([shape.x, shape.y, shape.z]))


def add_visual(link: ET.Element, part: Part, colour: Rgba) -> None:
    visual = sub(link, "visual", name=f"{part.name}_visual")
    add_pose(visual, part.xyz)
    add_shape(visual, part.shape)
    material = sub(visual, "material")
    sub(material, "diffuse", fmt_all([colour.r, colour.g, colour.b, colour.a]))


def add_collision(link: ET.Element, part: Part) -> None:
    collision = sub(link, "collision", name=part.name)
    add_pose(collision, part.xyz)
    add_shape(collision, part.shape)
    properties = sub(collision, f"{{{DRAKE_NS}}}proximity_properties")
    sub(properties, f"{{{DRAKE_NS}}}mu_dynamic", fmt(MU_DYNAMIC))
    sub(properties, f"{{{DRAKE_NS}}}mu_static", fmt(MU_STATIC))


def add_inertial(link: ET.Element, props: MassProperties) -> None:
    inertial = sub(link, "inertial")
    add_pose(inertial, props.com)
    sub(inertial, "mass", fmt(props.mass))
    inertia = sub(inertial, "inertia")
    names = {"ixx": (0, 0), "ixy": (0, 1), "ixz": (0, 2),
             "iyy": (1, 1), "iyz": (1, 2), "izz": (2, 2)}
    for name, (i, j) in names.items():
        sub(inertia, name, fmt(props.inertia[i, j]))


def marker_frame_name(marker: Marker) -> str:
    return f"marker_{marker.id:02d}"


def add_marker_visual(link: ET.Element, marker: Marker, xyz: Vec3,
                      name: str) -> None:
    visual = sub(link, "visual", name=name)
    add_pose(visual, xyz)
    mesh = sub(sub(visual, "geometry"), "mesh")
    sub(mesh, "uri", marker_uri(marker))


def add_marker_frame(model: ET.Element, marker: Marker, xyz: Vec3) -> None:
    """A frame at the marker's centre: x, y along the PNG's right and up."""
    frame = sub(model, "frame", name=marker_frame_name(marker),
                attached_to="body")
    add_pose(frame, xyz)


def new_model(name: str) -> tuple[ET.Element, ET.Element, ET.Element]:
    """An <sdf> root with one model and its link ``body`` (identity pose)."""
    root = ET.Element("sdf", version="1.9")
    root.append(ET.Comment(GENERATED_NOTE))
    model = sub(root, "model", name=name)
    link = sub(model, "link", name="body")
    return root, model, link


def to_xml(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return ('<?xml version="1.0"?>\n'
            + ET.tostring(root, encoding="unicode") + "\n")


def object_sdf(obj: SceneObject) -> str:
    root, model, link = new_model(obj.name)
    parts = object_parts(obj)
    add_inertial(link, uniform_mass_properties(parts, obj.mass))
    for part in parts:
        add_visual(link, part, obj.colour)
        add_collision(link, part)
    for foot in foot_parts(obj.shape):
        add_collision(link, foot)
    marker_xyz = (0.0, 0.0, shape_height(obj.shape) + MARKER_LIFT)
    add_marker_visual(link, obj.marker, marker_xyz, "marker")
    add_marker_frame(model, obj.marker, marker_xyz)
    return to_xml(root)


def table_sdf(table: Table) -> str:
    root, model, link = new_model("table")
    parts = table_parts(table)
    add_inertial(link, uniform_mass_properties(parts, table_mass(table)))
    for part in parts:
        is_top = part.name == "top"
        colour = table.top_colour if is_top else table.leg_colour
        add_visual(link, part, colour)
        if is_top:
            add_collision(link, part)
    for placed in table.markers:
        xyz = (placed.x, placed.y, MARKER_LIFT)
        name = marker_frame_name(placed.marker)
        add_marker_visual(link, placed.marker, xyz, name)
        add_marker_frame(model, placed.marker, xyz)
    return to_xml(root)


#: The floor: a slab this wide and thick [m], its top face at the model frame; wide
#: enough to catch an object flung off the table at several m/s.
#: A box, not a half-space: Drake 1.51 crashed on a <plane> among these models.
FLOOR = Box(20.0, 20.0, 0.1)
FLOOR_COLOUR = Rgba(0.55, 0.55, 0.55)


def floor_sdf() -> str:
    """The room's floor, so that nothing knocked off the table falls (and
    spins) forever."""
    root, model, link = new_model("floor")
    slab = Part("floor", FLOOR, (0.0, 0.0, -FLOOR.z / 2))
    add_visual(link, slab, FLOOR_COLOUR)
    add_collision(link, slab)
    return to_xml(root)


# ---------------------------------------------------------------------------
# Marker table (machine-readable).
# ---------------------------------------------------------------------------

MARKER_TABLE_COLUMNS = ("id", "model", "frame", "size_m")


def marker_table_csv(table: Table, objects: Sequence[SceneObject]) -> str:
    """One row per marker: its id, the model and frame at its centre, size.

    ``model`` is the model's name in its SDFormat file (the directives may
    rename an instance; readers then map the name). ``size_m`` is the side of
    the black square in metres.
    """
    all_markers(table, objects)  # Ids are unique.
    rows = [(placed.marker, "table") for placed in table.markers]
    rows += [(obj.marker, obj.name) for obj in objects]
    lines = [",".join(MARKER_TABLE_COLUMNS)]
    lines += [f"{marker.id},{model},{marker_frame_name(marker)},"
              f"{fmt(marker.size)}" for marker, model in rows]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# README.
# ---------------------------------------------------------------------------

def shape_text(shape: Shape) -> str:
    if isinstance(shape, Cylinder):
        return (f"cylinder r {fmt(shape.radius)} m, "
                f"h {fmt(shape.length)} m")
    return f"box {fmt(shape.x)} x {fmt(shape.y)} x {fmt(shape.z)} m"


def object_rows(objects: Sequence[SceneObject]) -> list[str]:
    rows = ["| object | `main` shape | extra | mass (kg) | marker id "
            "| marker size (m) |", "|---|---|---|---|---|---|"]
    for obj in objects:
        extra = "-"
        if obj.handle is not None:
            handle = handle_part(obj.shape, obj.handle)
            extra = f"handle: {shape_text(handle.shape)}, +x side"
        rows.append(f"| `{obj.name}` | {shape_text(obj.shape)} | {extra} "
                    f"| {fmt(obj.mass)} | {obj.marker.id} "
                    f"| {fmt(obj.marker.size)} |")
    return rows


def table_marker_rows(table: Table) -> list[str]:
    rows = ["| marker id | frame | x (m) | y (m) | size (m) |",
            "|---|---|---|---|---|"]
    for placed in table.markers:
        rows.append(f"| {placed.marker.id} | "
                    f"`table::{marker_frame_name(placed.marker)}` "
                    f"| {fmt(placed.x)} | {fmt(placed.y)} "
                    f"| {fmt(placed.marker.size)} |")
    return rows


def readme_intro(table: Table) -> list[str]:
    return [
        "# Scene models (`package://drake_sa_models/scene/`)",
        "",
        "<!-- Generated by generate_scene.py from its parameter table;"
        " do not edit. -->",
        "",
        "The tabletop of drake-sa: a table with fiducial markers and"
        " everyday objects, each",
        "carrying a marker on its top face. Everything here is written by"
        " `generate_scene.py`",
        "from the one parameter table at its top (object sizes are typical"
        " everyday sizes, our choice).",
        "",
        "- `table.sdf`: model `table`, link `body`. Model frame = centre of"
        " the top's upper surface,",
        f"  z up. Top {shape_text(table.top)} (collision `top`), four legs"
        f" down to z = -{fmt(table.height)} m,",
        f"  {fmt(table_mass(table))} kg. Weld it to the world in the"
        " directives.",
        "- `floor.sdf`: model `floor`, link `body`: a grey slab"
        f" {shape_text(FLOOR)} (collision `floor`), its top face",
        "  at the model frame. Weld it at the table's feet"
        f" (z = -{fmt(table.height)} m below",
        "  the top) so that whatever is knocked off the table comes to rest.",
        "- `objects/<name>.sdf`: model `<name>`, link `body`; model frame ="
        " centre of the BOTTOM face,",
        "  so a pose with z = 0 rests on the table top. The main collision"
        " geometry is named `main`",
        "  (SceneGraph name `<name>::main`; read by the grasp generator);"
        " other pieces have other",
        f"  names. Uniform-solid inertia, friction mu_dynamic"
        f" {fmt(MU_DYNAMIC)}, mu_static {fmt(MU_STATIC)}.",
        f"  Collision-only `foot_<i>` spheres (r {fmt(FOOT_RADIUS)} m, flush"
        " with the bottom face: box",
        f"  corners, {CYLINDER_FEET} on a cylinder's rim) let objects rest"
        " stably under point contact.",
        "- `markers/tag36h11_<id>.{png,obj,mtl}`: textured squares (OBJ +"
        " MTL + PNG, so that",
        "  both Meshcat and the VTK renderer show the texture).",
        "- `markers.csv`: every marker, one row each (`id,model,frame,size_m`;"
        " frame in that model,",
        "  size = side of the black square in m), read by"
        " `drake_sa.gaze.fiducials.load_marker_table`.",
        "",
    ]


def readme_objects(objects: Sequence[SceneObject]) -> list[str]:
    return ["## Objects", "", *object_rows(objects), ""]


def overhang_note(objects: Sequence[SceneObject]) -> str:
    """Which round tops the white corners of their marker overhang."""
    names = [o.name for o in objects if isinstance(o.shape, Cylinder)
             and marker_half_extent(o.marker) * math.sqrt(2) > o.shape.radius]
    if not names:
        return ""
    return (f" (on {', '.join(names)} the white corners overhang the"
            " top a little)")


def readme_markers(table: Table, objects: Sequence[SceneObject]) -> list[str]:
    return [
        "## Markers",
        "",
        f"AprilTag family `{TAG_FAMILY}` (what Pupil's surface tracker"
        " uses), generated with OpenCV",
        "(`cv2.aruco.DICT_APRILTAG_36h11`). \"Size\" is the side of the black"
        f" square ({black_square_cells()} cells);",
        f"a white quiet zone of {QUIET_ZONE_CELLS} cell surrounds it, so the"
        " whole square is",
        f"{fmt(texture_cells() / black_square_cells())} x size"
        f"{overhang_note(objects)}.",
        f"Textures have {PIXELS_PER_CELL} px per cell. Each mesh lies in its"
        " own x-y plane, normal +z,",
        "the PNG's top towards +y: seen from above (looking along -z,"
        " image-up along +y) it looks",
        f"like the PNG. Marker visuals float {fmt(MARKER_LIFT * 1000)} mm"
        " above their surface; each model",
        "also has a frame `marker_<id>` at the marker's centre (axes as the"
        " mesh).",
        "",
        "Table markers (table frame, all with the PNG's top towards"
        " table +y):",
        "",
        *table_marker_rows(table),
        "",
        "Object markers: centred on the top face, PNG top towards the"
        " object's +y:",
        "",
        "| marker id | object | frame |",
        "|---|---|---|",
        *[f"| {o.marker.id} | `{o.name}` | "
          f"`{o.name}::{marker_frame_name(o.marker)}` |" for o in objects],
        "",
    ]


def readme_usage() -> list[str]:
    return [
        "## Regenerate / check",
        "",
        "```",
        "python models/scene/generate_scene.py          # rewrite all files",
        "python models/scene/generate_scene.py --check  # fail if any differs",
        "```",
        "",
        "Edit the parameters in `generate_scene.py`, never the generated"
        " files. `--check` compares",
        "text files byte for byte and PNGs pixel for pixel.",
    ]


def readme(table: Table, objects: Sequence[SceneObject]) -> str:
    lines = (readme_intro(table) + readme_objects(objects)
             + readme_markers(table, objects) + readme_usage())
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------
# Generation, writing and checking.
# ---------------------------------------------------------------------------

def all_markers(table: Table, objects: Sequence[SceneObject]) -> list[Marker]:
    markers = [m.marker for m in table.markers] + [o.marker for o in objects]
    ids = [m.id for m in markers]
    if len(set(ids)) != len(ids):
        raise ValueError(f"marker ids must be unique, got {ids}")
    return markers


def generate(table: Table = TABLE,
             objects: Sequence[SceneObject] = OBJECTS) -> dict[str, bytes]:
    """All generated files: path relative to this folder -> contents."""
    files: dict[str, bytes] = {}
    for marker in all_markers(table, objects):
        stem = f"markers/{marker_stem(marker)}"
        files[f"{stem}.png"] = encode_png(cv2.cvtColor(marker_image(marker), cv2.COLOR_GRAY2BGR))
        files[f"{stem}.obj"] = marker_obj(marker).encode()
        files[f"{stem}.mtl"] = marker_mtl(marker).encode()
    files["table.sdf"] = table_sdf(table).encode()
    files["floor.sdf"] = floor_sdf().encode()
    for obj in objects:
        files[f"objects/{obj.name}.sdf"] = object_sdf(obj).encode()
    files["markers.csv"] = marker_table_csv(table, objects).encode()
    files["README.md"] = readme(table, objects).encode()
    return files


def write(files: Mapping[str, bytes], root: Path) -> None:
    for relative, contents in files.items():
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(contents)


def decode_png(data: bytes) -> np.ndarray | None:
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)


def same_png(a: bytes, b: bytes) -> bool:
    image_a, image_b = decode_png(a), decode_png(b)
    return (image_a is not None and image_b is not None
            and image_a.shape == image_b.shape
            and bool(np.array_equal(image_a, image_b)))


def stale_files(files: Mapping[str, bytes], root: Path) -> list[str]:
    """Files in the generated folders that the generator does not make."""
    patterns = ["markers/*.png", "markers/*.obj", "markers/*.mtl",
                "objects/*.sdf", "*.sdf", "*.csv"]
    present = {p.relative_to(root).as_posix()
               for pattern in patterns for p in root.glob(pattern)}
    return sorted(present - set(files))


def check(files: Mapping[str, bytes], root: Path) -> list[str]:
    """Human-readable problems; empty if the checked-in files are current."""
    problems = []
    for relative, expected in files.items():
        path = root / relative
        if not path.is_file():
            problems.append(f"missing: {relative}")
            continue
        actual = path.read_bytes()
        if actual == expected:
            continue
        if relative.endswith(".png") and same_png(actual, expected):
            continue
        problems.append(f"differs: {relative}")
    problems += [f"not generated (stale?): {p}"
                 for p in stale_files(files, root)]
    return problems


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="verify the checked-in files instead of "
                             "writing them")
    args = parser.parse_args(argv)
    files = generate()
    if not args.check:
        write(files, SCENE_DIR)
        print(f"wrote {len(files)} files under {SCENE_DIR}")
        return 0
    problems = check(files, SCENE_DIR)
    if problems:
        print(f"{SCENE_DIR}: {len(problems)} file(s) out of date with "
              "generate_scene.py:", file=sys.stderr)
        for problem in problems:
            print(f"  {problem}", file=sys.stderr)
        print(f"Regenerate with: python {Path(__file__).name} "
              "(in models/scene/)", file=sys.stderr)
        return 1
    print(f"{SCENE_DIR}: all {len(files)} generated files are up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
