"""Shared helpers of the sim tests: simple objects built with trimesh, hypotheses, a MuJoCo C two-hand scene."""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh

from mrjax.planning._hypotheses import Hypotheses
from mrjax.sim._collide import c_hands_collide, two_hand_model  # noqa: F401  (re-exported for the tests)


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


