"""Grasp closing: contacts on the surface, symmetric known cases, MJX == MuJoCo C, force-closure fraction."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from mrjax._errors import InputError
from mrjax.models import load_hand
from mrjax.planning._hypotheses import Hypotheses
from mrjax.sim import CloseConfig, close_hands
from mrjax.sim import _close

from _sim_helpers import box, cylinder, random_hypotheses, sphere


def _single(hand, pose, preshape, approach=(0, 0, 1.0)):
    return Hypotheses(poses=np.array([pose], float), preshape=np.array([preshape], float).reshape(1, hand.n_preshape),
                      approach=np.array([approach], float), embodiment=hand.name)


def _real(gs, g):
    m = np.asarray(gs.contacts.mask[g])
    return np.asarray(gs.contacts.points[g])[m], np.asarray(gs.contacts.normals[g])[m]


def _sharp_edge_distance(mesh, pts):
    """Distance from each point to the nearest sharp (> 5 deg) edge of the mesh."""
    sharp = mesh.face_adjacency_angles > np.radians(5)
    e = mesh.vertices[mesh.face_adjacency_edges[sharp]]  # (E, 2, 3)
    if len(e) == 0:
        return np.full(len(pts), np.inf)
    a, b = e[:, 0], e[:, 1]
    ab = b - a
    t = np.clip(np.einsum("pei,ei->pe", pts[:, None, :] - a[None], ab) / np.einsum("ei,ei->e", ab, ab)[None], 0, 1)
    c = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(pts[:, None, :] - c, axis=-1), axis=1)


def _closest_on_mesh(mesh, pts):
    """Brute-force closest point on a mesh (every triangle; trimesh's triangle kernel, no rtree needed)."""
    T = len(mesh.faces)
    tris = np.repeat(mesh.triangles[None], len(pts), axis=0).reshape(-1, 3, 3)
    q = np.repeat(pts, T, axis=0)
    c = trimesh.triangles.closest_point(tris, q).reshape(len(pts), T, 3)
    d = np.linalg.norm(c - pts[:, None], axis=-1)
    tri = np.argmin(d, axis=1)
    return c[np.arange(len(pts)), tri], d[np.arange(len(pts)), tri], tri


def _check_surface(obj, gs, *, normal_deg=5.0, edge_tol=2e-3, min_agree=1.0):
    """Every contact lies on obj.mesh (<= 1 mm); away from sharp edges its normal is the inward face normal (<= 5 deg).

    ``min_agree`` < 1 allows a fraction of normals to disagree: MuJoCo C's
    general convex-mesh collider (GJK/EPA) returns an unreliable normal for a
    few of the micrometre-deep penetrations the closing search ends at.
    """
    n_checked = n_bad = 0
    for g in range(gs.n):
        p, n = _real(gs, g)
        if len(p) == 0:
            continue
        closest, dist, tri = _closest_on_mesh(obj.mesh, p)
        assert np.all(dist <= 1e-3), (g, dist)
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-9)
        away = _sharp_edge_distance(obj.mesh, p) > edge_tol
        inward = -obj.mesh.face_normals[tri]
        ang = np.degrees(np.arccos(np.clip(np.sum(n * inward, axis=1), -1, 1)))
        n_bad += int(np.sum(ang[away] > normal_deg))
        if min_agree == 1.0:
            assert np.all(ang[away] <= normal_deg), (g, ang[away])
        n_checked += int(away.sum())
    assert n_checked == 0 or 1 - n_bad / n_checked >= min_agree, (n_bad, n_checked)
    return n_checked


def test_barrett_sphere_symmetric_three_finger_grasp():
    """Spherical pre-shape (fingers 120 deg apart) from below: fingers 1 and 2 mirror each other, all on the sphere."""
    hand, obj = load_hand("barrett"), sphere(0.04)
    gs = close_hands(hand, obj, _single(hand, [0, 0, -0.15, 1, 0, 0, 0], [np.pi / 3]), backend="mujoco")
    assert bool(gs.ok[0])
    p, n = _real(gs, 0)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 0.04, atol=1e-4)
    np.testing.assert_allclose(n, -p / np.linalg.norm(p, axis=1, keepdims=True), atol=np.radians(1))
    q = np.asarray(gs.joints[0])
    j = {k: i for i, k in enumerate(hand.joint_names)}
    np.testing.assert_allclose(q[j["f1_prox"]], q[j["f2_prox"]], atol=1e-6)
    np.testing.assert_allclose(q[j["f1_dist"]], q[j["f2_dist"]], atol=1e-6)
    # the contact set is symmetric under x -> -x (fingers 1 <-> 2)
    mirrored = p * [-1, 1, 1]
    d = np.linalg.norm(mirrored[:, None] - p[None], axis=-1)
    assert np.all(d.min(axis=1) < 1e-6)
    assert np.sum(p[:, 0] > 1e-3) == np.sum(p[:, 0] < -1e-3) >= 1
    # each of the three fingers touches the sphere, and none passes through it
    assert len(p) >= 3


def test_barrett_box_power_grasp_faces():
    """Spread 0 on a cube from below: fingers 1, 2 oppose finger 3 on opposite faces; palm-side contacts on the bottom face."""
    hand, obj = load_hand("barrett"), box((0.06, 0.06, 0.06))
    gs = close_hands(hand, obj, _single(hand, [0, 0, -0.15, 1, 0, 0, 0], [0.0]), backend="mujoco")
    assert bool(gs.ok[0])
    p, n = _real(gs, 0)
    assert np.all(np.abs(p).max(axis=1) > 0.03 - 1e-4)  # on the surface
    mirrored = p * [-1, 1, 1]
    assert np.all(np.linalg.norm(mirrored[:, None] - p[None], axis=-1).min(axis=1) < 1e-6)
    # opposing side contacts: some normal with +y and some with -y component (fingers vs thumb)
    assert (n[:, 1] > 0.3).any() and (n[:, 1] < -0.3).any()


@pytest.mark.parametrize("hand_name", ["barrett", "jaco"])
@pytest.mark.parametrize("make", [sphere, box, cylinder], ids=["sphere", "box", "cylinder"])
def test_contacts_on_surface_and_normals_c(hand_name, make):
    hand, obj = load_hand(hand_name), make()
    hyps = random_hypotheses(hand, 12, radius=0.2, seed=1, offset=0.01)
    gs = close_hands(hand, obj, hyps, backend="mujoco")
    assert gs.contacts.points.shape == (12, CloseConfig().n_contacts, 3)
    assert int(np.sum(np.asarray(gs.ok))) >= 6
    assert _check_surface(obj, gs, min_agree=1.0 if make is not cylinder else 0.85) >= 4  # contacts away from sharp edges whose normal was checked
    assert np.all(np.asarray(gs.contacts.mu) == hand.mu)
    # joints within limits, palm moved along the approach only
    q = np.asarray(gs.joints)
    assert np.all(q >= hand.q_lower - 1e-12) and np.all(q <= hand.q_upper + 1e-12)
    moved = np.asarray(gs.poses)[:, :3] - np.asarray(hyps.poses)[:, :3]
    np.testing.assert_allclose(np.cross(moved, hyps.approach), 0, atol=1e-12)
    np.testing.assert_array_equal(np.asarray(gs.poses)[:, 3:], hyps.poses[:, 3:] / np.linalg.norm(hyps.poses[:, 3:], axis=1, keepdims=True))


def _match(obj, gs_a, gs_b, g, tol):
    """Same contact regions: counts differ by at most the extra points of a line contact, every contact of one
    back end has a contact of the other within ``tol`` whose normal agrees within 5 deg (away from sharp edges,
    where any direction of the edge's normal cone is a valid contact normal)."""
    pa, na = _real(gs_a, g)
    pb, nb = _real(gs_b, g)
    assert abs(len(pa) - len(pb)) <= 2, (g, len(pa), len(pb))
    for (p, n), (q, m) in (((pa, na), (pb, nb)), ((pb, nb), (pa, na))):
        if len(p) == 0:
            continue
        assert len(q), g
        d = np.linalg.norm(p[:, None] - q[None], axis=-1)
        k = np.argmin(d, axis=1)
        assert d[np.arange(len(p)), k].max() < tol, (g, d.min(axis=1))
        away = _sharp_edge_distance(obj.mesh, p) > 2e-3
        assert np.all(np.sum(n * m[k], axis=1)[away] > np.cos(np.radians(5))), g


@pytest.mark.parametrize(
    "hand_name,make", [("barrett", sphere), ("jaco", box)], ids=["barrett-sphere", "jaco-box"]
)
def test_mjx_matches_mujoco_c(hand_name, make):
    hand, obj = load_hand(hand_name), make()
    hyps = random_hypotheses(hand, 6, radius=0.2, seed=2, offset=0.01)
    n0 = _close.TRACE_COUNT["mjx"]
    gs_x = close_hands(hand, obj, hyps, backend="mjx")
    gs_c = close_hands(hand, obj, hyps, backend="mujoco")
    np.testing.assert_array_equal(np.asarray(gs_x.ok), np.asarray(gs_c.ok))
    np.testing.assert_allclose(np.asarray(gs_x.joints), np.asarray(gs_c.joints), atol=1e-3)
    np.testing.assert_allclose(np.asarray(gs_x.poses), np.asarray(gs_c.poses), atol=1e-4)
    for g in range(hyps.n):
        # identical decisions (joints, poses above); contact points may differ along a line contact,
        # where MJX's capsule-box clipping and MuJoCo C pick different points of the same segment
        _match(obj, gs_x, gs_c, g, 0.015)
    _check_surface(obj, gs_x)
    # same shapes again: no retrace
    close_hands(hand, obj, hyps, backend="mjx")
    assert _close.TRACE_COUNT["mjx"] == n0 + 1


def test_multiprocess_matches_serial():
    hand, obj = load_hand("barrett"), box()
    hyps = random_hypotheses(hand, 4, seed=3)
    a = close_hands(hand, obj, hyps, backend="mujoco")
    b = close_hands(hand, obj, hyps, backend="mujoco-mp", processes=2)
    np.testing.assert_array_equal(np.asarray(a.contacts.points), np.asarray(b.contacts.points))
    np.testing.assert_array_equal(np.asarray(a.ok), np.asarray(b.ok))


def test_force_closure_fraction_reported():
    """ContactSets feed mrjax.quality directly; the symmetric sphere grasp is force closure (mu = 0.4)."""
    import jax
    from mrjax import quality

    hand = load_hand("barrett")
    sets = []
    for make in (sphere, box):
        gs = close_hands(hand, make(), random_hypotheses(hand, 10, seed=4, offset=0.005), backend="mujoco")
        sets.append((make.__name__, gs))
    sym = close_hands(hand, sphere(), _single(hand, [0, 0, -0.15, 1, 0, 0, 0], [np.pi / 3]), backend="mujoco")
    sets.append(("symmetric", sym))
    # one batched call (one compile) for all grasps
    cs = jax.tree_util.tree_map(lambda *x: jax.numpy.concatenate(x), *[g.contacts for _, g in sets])
    fc = np.asarray(quality.force_closure(quality.primitive_wrenches(cs)))
    ok = np.concatenate([np.asarray(g.ok) for _, g in sets])
    fractions = {"sphere": float(np.mean(fc[:10] & ok[:10])), "box": float(np.mean(fc[10:20] & ok[10:20]))}
    print("force-closure fraction (Barrett, 10 random hypotheses):", fractions)
    assert all(0.0 <= f <= 1.0 for f in fractions.values())
    assert bool(fc[20]) and bool(ok[20])


def test_boundary_errors():
    hand, obj = load_hand("barrett"), sphere()
    good = _single(hand, [0, 0, -0.15, 1, 0, 0, 0], [0.0])
    with pytest.raises(InputError, match="embodiment"):
        close_hands(load_hand("jaco"), obj, good, backend="mujoco")
    with pytest.raises(InputError, match="backend"):
        close_hands(hand, obj, good, backend="graspit")
    bad = Hypotheses(poses=np.zeros((1, 7)), preshape=np.zeros((1, 1)), approach=np.array([[0, 0, 1.0]]), embodiment="barrett")
    with pytest.raises(InputError, match="quaternion"):
        close_hands(hand, obj, bad, backend="mujoco")
    with pytest.raises(InputError, match="preshape"):
        close_hands(hand, obj, Hypotheses(poses=good.poses, preshape=np.zeros((1, 2)), approach=good.approach, embodiment="barrett"))
    # a hand that starts inside the object is not ok
    inside = close_hands(hand, obj, _single(hand, [0, 0, -0.01, 1, 0, 0, 0], [0.0]), backend="mujoco")
    assert not bool(inside.ok[0])
