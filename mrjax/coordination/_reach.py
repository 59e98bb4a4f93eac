"""Reachability of grasps by each robot's arm (Ch. 6.2.2: "the reachability and collision checks are performed
in a centralized manner ... to filter out the unreachable or colliding grasps for the object pose").

:func:`grasp_reachability` asks the arm's damped least-squares IK (:func:`mrjax.kinematics.ik_dls`, jitted and
batched) for every closed grasp's palm pose, from several start configurations at once, and calls a grasp
reachable when one of them converges within the joint limits and, given the object, leaves the arm's links clear of
the object and the floor (:func:`arm_collisions`, MuJoCo C's collision detection on the arm at that configuration
beside the object's convex parts); :func:`reachable_grasps` marks the others failed
(``GraspSet.ok``), so that :func:`mrjax.coordination.quality_tables` makes them invalid for every approach, as the
dissertation filtered its grasp sets before coordinating.

Frames: the grasps' palm poses are in the object frame; ``T_obj_base`` places the arm's base in that frame and
``T_ee_palm`` is the hand's mount on the arm's end-effector site (default identity: the palm frame is the site
frame). Written here because reachability of a grasp set is glue between mrjax's IK and its grasp sets.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mrjax._errors import InputError


def _as_T(T, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InputError(f"{name}: expected a finite (4, 4) homogeneous transform, got shape {T.shape}")
    R = T[:3, :3]
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.allclose(T[3], [0, 0, 0, 1]) and np.linalg.det(R) > 0):
        raise InputError(f"{name}: expected a rigid transform (rotation block orthonormal, last row 0 0 0 1)")
    return T


def _pose_to_T(poses: np.ndarray) -> np.ndarray:
    """``(G, 7)`` position + quaternion wxyz -> ``(G, 4, 4)``."""
    from scipy.spatial.transform import Rotation

    T = np.tile(np.eye(4), (len(poses), 1, 1))
    q = poses[:, 3:] / np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    T[:, :3, :3] = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    T[:, :3, 3] = poses[:, :3]
    return T


def grasp_reachability(grasps, arm, T_obj_base, *, T_ee_palm=None, restarts: int = 32, seed: int = 0,
                       tol_pos: float = 1e-3, tol_rot: float = 1e-2, max_iters: int = 300, obj=None,
                       floor: bool = True, clearance: float = 0.0):
    """Which grasps of ``grasps`` the arm can reach: ``(reachable (G,) bool, q (G, n) joint solution)``.

    Args:
        grasps: a :class:`mrjax.sim.GraspSet` (palm poses in the object frame).
        arm: a :class:`mrjax.kinematics.Arm` (``load_arm("jaco")``, ``load_arm("kuka_lwr4p")``).
        T_obj_base: ``(4, 4)`` the arm's base in the object frame.
        T_ee_palm: ``(4, 4)`` the palm frame in the arm's end-effector site frame (default identity).
        restarts: start configurations per grasp (the first is the middle of the joint ranges, the rest
            uniform in the limits, from ``seed``); all are solved in one batched IK call.
        tol_pos, tol_rot: [m], [rad] convergence tolerances of the IK.
        max_iters: IK iteration cap.
        obj: the object (an ``mrjax.models`` object with convex ``collision_meshes``); when given, a start
            counts only if the arm at its solution is collision-free (:func:`arm_collisions`, with ``floor``
            and ``clearance``); None: reachability alone.

    Returns:
        ``reachable``: a start converged (failed closings are never reachable) and, with ``obj``, left the arm
        clear; ``q``: the joint angles of the first such start (NaN where none).

    Raises:
        InputError: a bad transform, ``restarts < 1``, or grasps without ``poses``.
    """
    import jax.numpy as jnp

    from mrjax.kinematics import ik_dls

    if not isinstance(restarts, (int, np.integer)) or isinstance(restarts, bool) or restarts < 1:
        raise InputError(f"restarts: expected an int >= 1, got {restarts!r}")
    poses = np.asarray(grasps.poses, dtype=float) if hasattr(grasps, "poses") and hasattr(grasps, "ok") else None
    if poses is None or poses.ndim != 2 or poses.shape[1] != 7:
        raise InputError(f"grasps: expected a GraspSet with poses (G, 7), got {type(grasps).__name__}")
    T_ob = _as_T(T_obj_base, "T_obj_base")
    T_ep = np.eye(4) if T_ee_palm is None else _as_T(T_ee_palm, "T_ee_palm")
    ok = np.asarray(grasps.ok, dtype=bool) & np.all(np.isfinite(poses), axis=1)
    safe = np.where(ok[:, None], poses, np.array([0, 0, 0, 1.0, 0, 0, 0]))
    # target of the end-effector site in the base frame: T_base_ee = T_base_obj T_obj_palm T_palm_ee
    T_target = np.linalg.inv(T_ob)[None] @ _pose_to_T(safe) @ np.linalg.inv(T_ep)[None]
    dtype = np.asarray(arm.q_min).dtype
    lo, hi = np.asarray(arm.q_min, float), np.asarray(arm.q_max, float)
    rng = np.random.default_rng(seed)
    starts = np.concatenate([((lo + hi) / 2)[None], rng.uniform(lo, hi, size=(restarts - 1, len(lo)))])
    G = len(poses)
    q0 = np.broadcast_to(starts[:, None], (restarts, G, len(lo))).astype(dtype)
    Tt = np.broadcast_to(T_target[None], (restarts, G, 4, 4)).astype(dtype)
    q, info = ik_dls(arm, jnp.asarray(Tt), jnp.asarray(q0), tol_pos=tol_pos, tol_rot=tol_rot, max_iters=max_iters)
    conv = np.asarray(info.converged) & ok[None]
    if obj is not None and conv.any():
        r_idx, g_idx = np.nonzero(conv)
        hit = arm_collisions(arm, np.asarray(q)[r_idx, g_idx], T_obj_base, obj, floor=floor, clearance=clearance)
        conv[r_idx[hit], g_idx[hit]] = False
    reachable = conv.any(axis=0)
    first = np.argmax(conv, axis=0)
    q_sol = np.where(reachable[:, None], np.asarray(q)[first, np.arange(G)], np.nan)
    return reachable, q_sol


def reachable_grasps(grasps, arm, T_obj_base, **kwargs):
    """``grasps`` with ``ok`` False where :func:`grasp_reachability` finds no arm configuration, and the mask.

    Returns:
        ``(GraspSet, reachable (G,) bool)``.
    """
    reach, _ = grasp_reachability(grasps, arm, T_obj_base, **kwargs)
    return _mark_unreachable(grasps, reach), reach


def _mark_unreachable(grasps, reach):
    """``grasps`` with ``ok`` False where ``reach`` ((G,) bool) is False."""
    import jax.numpy as jnp

    return dataclasses.replace(grasps, ok=jnp.asarray(np.asarray(grasps.ok, dtype=bool) & reach))


def _arm_mjcf(arm):
    """The parsed MJCF root of ``arm``'s model in ``data/arms/`` (its links' collision geometry)."""
    import xml.etree.ElementTree as ET

    from mrjax.kinematics._dh import DATA_ARMS

    path = DATA_ARMS / f"{arm.name}.xml"
    if not path.exists():
        raise InputError(f"arm: expected an arm of data/arms/ (its MJCF gives the link geometry), got {arm.name!r}")
    return ET.parse(path).getroot()


def _in_contact(m, d, below: float) -> bool:
    """MuJoCo C kinematics and collision detection at ``d.qpos``: a contact closer than ``below``?"""
    import mujoco

    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    return bool(d.ncon) and bool(np.any(d.contact.dist[: d.ncon] < below))


def _arm_scene_xml(arm, obj, T_obj_base, *, floor: bool, clearance: float) -> str:
    """MJCF of the arm (world = its base frame) beside the object's convex parts and, optionally, the floor.

    Only arm-object and arm-floor pairs collide: arm geoms have contype 1 / conaffinity 0, object and floor
    geoms contype 0 / conaffinity 1. The last link (the hand's mount; the hand's own collisions are those of the
    grasp closing) collides with nothing, the first link (on the floor) not with the floor.
    """
    import xml.etree.ElementTree as ET

    from mrjax.sim._scene import _fmt, _mat_to_quat, object_elements

    root = _arm_mjcf(arm)
    for g in root.iter("geom"):
        g.set("contype", "1")
        g.set("conaffinity", "0")
        g.set("margin", repr(float(clearance)))
    links = [b for b in root.find("worldbody").iter("body") if b.find("joint") is not None]
    for g in links[-1].findall("geom"):
        g.set("contype", "0")
    assets, geoms = object_elements(obj, "convex")
    if assets:
        a = root.find("asset")
        if a is None:
            a = ET.SubElement(root, "asset")
        a.extend(assets)
    T_bo = np.linalg.inv(T_obj_base)
    ob = ET.SubElement(root.find("worldbody"), "body", name="mrjax_object", pos=_fmt(T_bo[:3, 3]),
                       quat=_fmt(_mat_to_quat(T_bo[:3, :3])))
    ob.extend(geoms)
    if floor:
        zmin = float(np.asarray(obj.mesh.vertices)[:, 2].min())
        fb = ET.SubElement(ob, "body", name="mrjax_floor", pos=f"0 0 {zmin!r}")
        ET.SubElement(fb, "geom", name="mrjax_floor", type="plane", size="0 0 1", contype="0", conaffinity="1")
        c = root.find("contact")
        if c is None:
            c = ET.SubElement(root, "contact")
        ET.SubElement(c, "exclude", body1="mrjax_floor", body2=links[0].get("name"))
    return ET.tostring(root, encoding="unicode")


def arm_collisions(arm, q, T_obj_base, obj, *, floor: bool = True, clearance: float = 0.0) -> np.ndarray:
    """Which arm configurations hit the object or the floor: ``(K,)`` bool (Ch. 6.2.2's collision check).

    The arm's links (capsules of its MJCF in ``data/arms/``) at each configuration against the object's convex
    parts and, with ``floor``, the support plane under the object (its lowest vertex), by MuJoCo C's collision
    detection (``mj_kinematics`` + ``mj_collision``). Not checked: the last link, which carries the hand (the
    hand's collisions with the object are the grasp closing's), the first link against the floor it stands on,
    and links against each other or another arm.

    Args:
        arm: a :class:`mrjax.kinematics.Arm` of ``data/arms/`` (``load_arm("jaco")``, ``"kuka_lwr4p"``).
        q: ``(K, n)`` or ``(n,)`` joint angles.
        T_obj_base: ``(4, 4)`` the arm's base in the object frame.
        obj: the object (convex ``collision_meshes``, else its mesh's convex hull; ``mesh`` for the floor).
        floor: check the floor too.
        clearance: [m] a link closer than this to the object or floor counts as a collision (0: touching or
            penetrating only).

    Raises:
        InputError: bad ``q`` shape, non-finite ``q``, negative ``clearance``, an arm without an MJCF in
            ``data/arms/``, or a bad transform.
    """
    import mujoco

    T_ob = _as_T(T_obj_base, "T_obj_base")
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    if q.ndim != 2 or q.shape[1] != arm.n_dof:
        raise InputError(f"q: expected shape (K, {arm.n_dof}) or ({arm.n_dof},), got {np.shape(q)}")
    if not np.all(np.isfinite(q)):
        raise InputError("q: expected finite joint angles")
    if not (np.isfinite(clearance) and clearance >= 0):
        raise InputError(f"clearance: expected a finite value >= 0, got {clearance!r}")
    m = mujoco.MjModel.from_xml_string(_arm_scene_xml(arm, obj, T_ob, floor=floor, clearance=float(clearance)))
    d = mujoco.MjData(m)
    out = np.zeros(len(q), dtype=bool)
    for k, qk in enumerate(q):
        d.qpos[: arm.n_dof] = qk
        out[k] = _in_contact(m, d, clearance)
    return out[0] if single else out


def _arm_bodies(arm, prefix: str, T_world_base: np.ndarray, contype: int, conaffinity: int):
    """(the arm's <default> children, its base <body> placed at ``T_world_base``), every name prefixed."""
    import copy

    from mrjax.sim._scene import _fmt, _mat_to_quat

    root = _arm_mjcf(arm)
    base = copy.deepcopy(root.find("worldbody").find("body"))
    for el in base.iter():
        if "name" in el.attrib:
            el.set("name", prefix + el.get("name"))
        if el.tag == "geom":
            el.set("contype", str(contype))
            el.set("conaffinity", str(conaffinity))
            el.set("type", el.get("type", "capsule"))
    base.set("pos", _fmt(T_world_base[:3, 3]))
    base.set("quat", _fmt(_mat_to_quat(T_world_base[:3, :3])))
    return copy.deepcopy(root.find("default")), base


def arms_collide(arm_a, q_a, T_obj_base_a, arm_b, q_b, T_obj_base_b) -> np.ndarray:
    """Which pairs of configurations of two arms make their links intersect: ``(K_a, K_b)`` bool.

    Both arms (every link, the hands' mounts included; the hands themselves are
    :func:`mrjax.sim.hand_collisions`' business) in the object frame at their bases ``T_obj_base_*``; MuJoCo C's
    collision detection on each pair of configurations, only links of different arms collided. A row or column of
    non-finite angles (no IK solution) collides with nothing.

    Args:
        arm_a, arm_b: :class:`mrjax.kinematics.Arm` of ``data/arms/``.
        q_a, q_b: ``(K_a, n_a)``, ``(K_b, n_b)`` joint angles (NaN rows allowed).
        T_obj_base_a, T_obj_base_b: ``(4, 4)`` the bases in the object frame.

    Raises:
        InputError: bad shapes or transforms, or an arm without an MJCF in ``data/arms/``.
    """
    import xml.etree.ElementTree as ET

    import mujoco

    qs = []
    for name, arm, q in (("q_a", arm_a, q_a), ("q_b", arm_b, q_b)):
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != arm.n_dof:
            raise InputError(f"{name}: expected shape (K, {arm.n_dof}), got {q.shape}")
        qs.append(q)
    Ta, Tb = _as_T(T_obj_base_a, "T_obj_base_a"), _as_T(T_obj_base_b, "T_obj_base_b")
    root = ET.Element("mujoco", model="two_arms")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    top = ET.SubElement(root, "default")
    wb = ET.SubElement(root, "worldbody")
    for prefix, arm, T, ct, ca in (("a_", arm_a, Ta, 1, 0), ("b_", arm_b, Tb, 0, 1)):
        default, base = _arm_bodies(arm, prefix, T, ct, ca)
        sub = ET.SubElement(top, "default", attrib={"class": prefix + "arm"})
        sub.extend(list(default))
        base.set("childclass", prefix + "arm")
        wb.append(base)
    m = mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))
    d = mujoco.MjData(m)
    na = arm_a.n_dof
    fin = [np.all(np.isfinite(q), axis=1) for q in qs]
    out = np.zeros((len(qs[0]), len(qs[1])), dtype=bool)
    for i in np.nonzero(fin[0])[0]:
        d.qpos[:na] = qs[0][i]
        for j in np.nonzero(fin[1])[0]:
            d.qpos[na:] = qs[1][j]
            out[i, j] = _in_contact(m, d, 0.0)
    return out
