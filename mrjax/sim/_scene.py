"""MJCF scenes for grasp closing: one hand fixed at the world origin, one object.

Frames. The palm frame is the world frame; the object is a body on a free
joint whose pose ``T_palm_obj`` is written into ``qpos[0:7]`` (position,
quaternion wxyz), and the hand joints follow in ``qpos[7:]``. Closing is
kinematic (see ``mrjax.sim._close``): the free joint is never integrated, it
only lets MuJoCo C and MJX treat the object as a movable body so that its
geoms collide with the (static) palm. Moving the object instead of a mocap
palm also keeps MJX's kinematics simple (the whole hand tree is rooted in the
world).

Object geometry. ``geometry="primitives"`` uses the object's ``primitives``
(MJX collides capsules/boxes with spheres and boxes in closed form);
``"convex"`` uses its convex ``collision_meshes`` as MuJoCo mesh geoms
(MJX's general convex-convex path, slower). ``"auto"`` takes primitives when
every primitive is a sphere or a box (MJX has no box-cylinder collider, and a
palm is a box) and their union's bounds match the object mesh's bounds within
1 mm, otherwise convex parts.

Primitives: ``mrjax.models`` ``Primitive`` objects (``kind``, ``params`` with
full ``extents`` / ``radius`` and ``height``, ``T_obj_prim``), or tuples in
MuJoCo's convention: ``("box", half_extents (3,), T)``, ``("sphere", (radius,), T)``, ``("cylinder", (radius, half_height), T)``
with the cylinder axis along the primitive frame's z; ``T = T_obj_prim``
(4, 4).

Geoms: hand geoms have contype 1 / conaffinity 0, object geoms contype 0 /
conaffinity 1: hand-object pairs are the only pairs collided.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET

import numpy as np

from mrjax._errors import InputError

OBJECT_BODY = "object"
_MESH_TOL = 1e-3


def _fmt(a) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(a))


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, dtype=float).reshape(9))
    return q


def _primitive_geoms(obj) -> list[dict] | None:
    prims = getattr(obj, "primitives", None) or []
    out = []
    for prim in prims:
        if hasattr(prim, "kind"):  # mrjax.models Primitive: full extents / radius + height
            kind, pd, T = prim.kind, prim.params, np.asarray(prim.T_obj_prim, dtype=float)
            if kind == "box":
                params = np.asarray(pd["extents"], dtype=float).ravel() / 2
            elif kind == "cylinder":
                params = np.array([pd["radius"], pd["height"] / 2], dtype=float)
            else:
                params = np.array([pd["radius"]], dtype=float)
        else:
            kind, params, T = prim[0], np.asarray(prim[1], dtype=float).ravel(), np.asarray(prim[2], dtype=float)
        if T.shape != (4, 4):
            raise InputError(f"obj.primitives: expected T_obj_prim of shape (4, 4), got {T.shape}")
        kind = str(kind).lower()
        if kind == "box" and params.size == 3:
            size = params
        elif kind == "sphere" and params.size >= 1:
            size = params[:1]
        elif kind == "cylinder" and params.size == 2:
            size = params
        else:
            return None
        out.append(dict(type=kind, size=size, pos=T[:3, 3], quat=_mat_to_quat(T[:3, :3])))
    return out


def _primitive_bounds(geoms: list[dict]) -> np.ndarray:
    import trimesh

    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for g in geoms:
        s = g["size"]
        if g["type"] == "box":
            m = trimesh.creation.box(extents=2 * s)
        elif g["type"] == "sphere":
            m = trimesh.creation.icosphere(subdivisions=3, radius=s[0])
        else:
            m = trimesh.creation.cylinder(radius=s[0], height=2 * s[1], sections=64)
        T = np.eye(4)
        import mujoco

        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, g["quat"])
        T[:3, :3] = R.reshape(3, 3)
        T[:3, 3] = g["pos"]
        m.apply_transform(T)
        lo, hi = np.minimum(lo, m.bounds[0]), np.maximum(hi, m.bounds[1])
    return np.stack([lo, hi])


def choose_geometry(obj, geometry: str = "auto") -> str:
    """Resolve ``"auto"`` to ``"primitives"`` or ``"convex"`` for this object (see module docstring)."""
    if geometry not in ("auto", "primitives", "convex"):
        raise InputError(f"geometry: expected 'auto', 'primitives' or 'convex', got {geometry!r}")
    if geometry != "auto":
        return geometry
    prims = _primitive_geoms(obj)
    if prims and all(g["type"] in ("box", "sphere") for g in prims):
        mesh = getattr(obj, "mesh", None)
        if mesh is None or np.max(np.abs(_primitive_bounds(prims) - np.asarray(mesh.bounds))) <= _MESH_TOL:
            return "primitives"
    return "convex"


def object_elements(obj, geometry: str) -> tuple[list[ET.Element], list[ET.Element]]:
    """(asset elements, geom elements) of the object for the chosen geometry."""
    assets, geoms = [], []
    if geometry == "primitives":
        prims = _primitive_geoms(obj)
        if not prims:
            raise InputError("obj: geometry='primitives' needs obj.primitives of box/sphere/cylinder")
        for i, g in enumerate(prims):
            geoms.append(
                ET.Element(
                    "geom",
                    name=f"obj_{i}",
                    type=g["type"],
                    size=_fmt(g["size"]),
                    pos=_fmt(g["pos"]),
                    quat=_fmt(g["quat"]),
                )
            )
    else:
        parts = getattr(obj, "collision_meshes", None) or []
        if not parts:
            mesh = getattr(obj, "mesh", None)
            if mesh is None:
                raise InputError("obj: expected collision_meshes (convex parts) or a mesh")
            parts = [mesh.convex_hull]
        for i, part in enumerate(parts):
            v = np.asarray(part.vertices, dtype=float)
            if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 4:
                raise InputError(f"obj.collision_meshes[{i}]: expected a mesh with >= 4 vertices")
            assets.append(ET.Element("mesh", name=f"obj_part_{i}", vertex=_fmt(v), maxhullvert="64"))
            geoms.append(ET.Element("geom", name=f"obj_{i}", type="mesh", mesh=f"obj_part_{i}"))
    for g in geoms:
        g.set("contype", "0")
        g.set("conaffinity", "1")
        g.set("margin", "0")
        g.set("rgba", "0.8 0.5 0.2 1")
    return assets, geoms


def hand_elements(hand, *, prefix: str = "") -> tuple[ET.Element, ET.Element]:
    """(the hand's <default> element, its palm <body> element) from the hand's MJCF.

    With ``prefix`` every name (bodies, joints, geoms, classes) is prefixed, so
    two hands can share one scene.
    """
    root = ET.parse(hand.xml_path).getroot()
    default = copy.deepcopy(root.find("default"))
    palm = copy.deepcopy(root.find("worldbody").find("body"))
    palm.attrib.pop("mocap", None)
    if prefix:
        for el in list(default.iter()) + list(palm.iter()):
            for key in ("name", "class", "childclass"):
                if key in el.attrib:
                    el.set(key, prefix + el.get(key))
    return default, palm


def scene_xml(hand, obj, *, geometry: str) -> str:
    """MJCF text of the closing scene (hand at the world origin, object on a free joint)."""
    default, palm = hand_elements(hand)
    assets, geoms = object_elements(obj, geometry)
    root = ET.Element("mujoco", model=f"close_{hand.name}")
    ET.SubElement(root, "compiler", angle="radian")
    ET.SubElement(root, "option", timestep="0.002")
    root.append(default)
    if assets:
        a = ET.SubElement(root, "asset")
        a.extend(assets)
    wb = ET.SubElement(root, "worldbody")
    wb.append(palm)
    ob = ET.SubElement(wb, "body", name=OBJECT_BODY)
    ET.SubElement(ob, "freejoint", name="object_free")
    ob.extend(geoms)
    return ET.tostring(root, encoding="unicode")
