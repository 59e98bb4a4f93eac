"""Shared helpers of the sim tests: simple objects built with trimesh, hypotheses, a MuJoCo C two-hand scene."""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import trimesh

from mrjax.planning._hypotheses import Hypotheses
from mrjax.sim._scene import hand_elements


@dataclasses.dataclass
class SimpleObject:
    name: str
    mesh: trimesh.Trimesh
    primitives: list
    collision_meshes: list


def sphere(r=0.04):
    return SimpleObject("sphere", trimesh.creation.icosphere(4, r), [("sphere", [r], np.eye(4))], [trimesh.creation.icosphere(2, r)])


def box(extents=(0.06, 0.06, 0.06)):
    m = trimesh.creation.box(extents=extents)
    return SimpleObject("box", m, [("box", np.asarray(extents) / 2, np.eye(4))], [m])


def cylinder(r=0.03, h=0.12):
    m = trimesh.creation.cylinder(radius=r, height=h, sections=32)
    return SimpleObject("cylinder", m, [("cylinder", [r, h / 2], np.eye(4))], [m])


def quat_from_z(a):
    """Unit quaternion (wxyz) rotating +z onto the unit vector ``a``."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    z = np.array([0, 0, 1.0])
    c = float(z @ a)
    if c < -1 + 1e-12:
        return np.array([0.0, 1.0, 0.0, 0.0])
    v = np.cross(z, a)
    q = np.array([1 + c, *v])
    return q / np.linalg.norm(q)


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def random_hypotheses(hand, n, *, radius=0.2, seed=0, offset=0.0):
    """n hypotheses on a sphere of ``radius`` around the origin, approaching the origin (plus a lateral offset)."""
    rng = np.random.default_rng(seed)
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    poses, app = [], []
    for d in dirs:
        a = -d
        q = quat_from_z(a)
        roll = rng.uniform(0, 2 * np.pi)
        q = quat_mul(q, np.array([np.cos(roll / 2), 0, 0, np.sin(roll / 2)]))
        lateral = np.cross(a, rng.normal(size=3))
        lateral = offset * lateral / np.linalg.norm(lateral)
        poses.append(np.concatenate([d * radius + lateral, q]))
        app.append(a)
    pre = np.tile(list(hand.preshapes.values())[1 % len(hand.preshapes)], (n, 1)).reshape(n, hand.n_preshape)
    if hand.n_preshape:
        pre = rng.uniform(hand.preshape_lower, np.minimum(hand.preshape_upper, np.pi / 2), size=(n, hand.n_preshape))
    return Hypotheses(poses=np.array(poses), preshape=pre, approach=np.array(app), embodiment=hand.name)


def two_hand_model(hand_a, hand_b):
    """MuJoCo C scene with hand A static at the origin and hand B on a free joint; A-B pairs only, margin 0."""
    import mujoco

    da, pa = hand_elements(hand_a, prefix="a_")
    db, pb = hand_elements(hand_b, prefix="b_")
    for el in db.iter("geom"):
        el.set("contype", "0")
        el.set("conaffinity", "1")
    for d in (da, db):
        for el in d.iter("geom"):
            el.set("margin", "0")
    root = ET.Element("mujoco")
    ET.SubElement(root, "compiler", angle="radian")
    dflt = ET.SubElement(root, "default")
    dflt.extend(list(da) + list(db))
    wb = ET.SubElement(root, "worldbody")
    wb.append(pa)
    ET.SubElement(pb, "freejoint", name="b_free")
    pb.insert(0, pb[-1])
    pb.remove(pb[-1])
    wb.append(pb)
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def c_hands_collide(m, hand_a, pose_a, q_a, hand_b, pose_b, q_b):
    """MuJoCo C: do hand A (pose_a, q_a) and hand B intersect? Poses are T_obj_palm (7,)."""
    import mujoco

    d = mujoco.MjData(m)
    # express B relative to A's palm (A sits at the origin)
    Ra = np.zeros(9)
    mujoco.mju_quat2Mat(Ra, pose_a[3:])
    Ra = Ra.reshape(3, 3)
    qa_inv = np.array([pose_a[3], -pose_a[4], -pose_a[5], -pose_a[6]])
    p = Ra.T @ (pose_b[:3] - pose_a[:3])
    qrel = np.zeros(4)
    mujoco.mju_mulQuat(qrel, qa_inv, pose_b[3:])
    adr = m.jnt_qposadr[m.joint("b_free").id]
    d.qpos[adr : adr + 3] = p
    d.qpos[adr + 3 : adr + 7] = qrel
    for h, pre, q in ((hand_a, "a_", q_a), (hand_b, "b_", q_b)):
        for n, v in zip(h.joint_names, q):
            d.qpos[m.jnt_qposadr[m.joint(pre + n).id]] = v
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    return bool(any(d.contact.dist[i] < 0 for i in range(d.ncon)))
