"""Contact models and primitive wrenches (3.1)-(3.8), (3.20): hand-computed cases and invariants."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog
import jax
import jax.numpy as jnp

from mrjax import quality as mq
from mrjax._errors import InputError


def test_frictionless_wrench_by_hand():
    # contact at p = (1, 0, 0) pushing along +z: torque p x n = (0, -1, 0); lambda = 2
    cs = mq.ContactSet.create([[1.0, 0, 0]], [[0.0, 0, 1]], 0.3)
    ws = mq.primitive_wrenches(cs, contact_model="frictionless", torque_scale=2.0)
    np.testing.assert_allclose(np.asarray(ws.w), [[0, 0, 1, 0, -0.5, 0]], atol=1e-15)
    assert ws.n_contacts == 1 and ws.contact_index.tolist() == [0]


def test_hard_finger_edges_by_hand():
    # n = (0, 0, 1): Frisvad's basis is o = (1, 0, 0), t = (0, 1, 0)
    cs = mq.ContactSet.create([[0.0, 2.0, 0.0]], [[0.0, 0, 1]], 0.5)
    ws = mq.primitive_wrenches(cs, n_edges=4)
    f = np.array([[0.5, 0, 1], [0, 0.5, 1], [-0.5, 0, 1], [0, -0.5, 1]])
    tau = np.cross([0.0, 2.0, 0.0], f) / 2.0  # lambda = max ||p|| = 2 (3.20)
    np.testing.assert_allclose(np.asarray(ws.w), np.concatenate([f, tau], 1), atol=1e-15)
    assert float(ws.torque_scale) == 2.0


def test_cone_edges_normal_component_one_and_tangential_mu():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[0] = [0, 0, -1]  # the singular point of the basis
    n[1] = [0, 1e-9, -1]
    n[1] /= np.linalg.norm(n[1])
    mu = rng.uniform(0, 1.5, size=50)
    v = np.asarray(mq.friction_cone_edges(jnp.asarray(n), jnp.asarray(mu), n_edges=8))
    fn = np.einsum("ckj,cj->ck", v, n)
    np.testing.assert_allclose(fn, 1.0, atol=1e-12)
    tang = v - fn[..., None] * n[:, None, :]
    np.testing.assert_allclose(np.linalg.norm(tang, axis=-1), np.repeat(mu[:, None], 8, 1), atol=1e-12)
    vu = np.asarray(mq.friction_cone_edges(jnp.asarray(n), jnp.asarray(mu), n_edges=8, edge_norm="unit"))
    np.testing.assert_allclose(np.linalg.norm(vu, axis=-1), 1.0, atol=1e-12)


def test_tangent_basis_orthonormal_right_handed_smooth():
    rng = np.random.default_rng(1)
    n = rng.normal(size=(200, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    o, t = (np.asarray(a) for a in mq.tangent_basis(jnp.asarray(n)))
    np.testing.assert_allclose(np.einsum("ij,ij->i", o, n), 0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t, n), 0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", o, t), 0, atol=1e-12)
    np.testing.assert_allclose(np.cross(o, t), n, atol=1e-12)
    # smooth (Lipschitz) away from n = -z: a tiny move of n moves the basis by a comparable amount
    d = rng.normal(size=(200, 3)) * 1e-7
    n2 = n + d
    n2 /= np.linalg.norm(n2, axis=1, keepdims=True)
    o2, _ = (np.asarray(a) for a in mq.tangent_basis(jnp.asarray(n2)))
    far = n[:, 2] > -0.9
    assert np.max(np.linalg.norm(o2 - o, axis=1)[far]) < 1e-5
    # singular point: finite values and gradients
    jac = jax.jacfwd(lambda x: mq.tangent_basis(x)[0])(jnp.asarray([0.0, 0.0, -1.0]))
    assert np.all(np.isfinite(np.asarray(jac)))


def test_tangent_basis_float32_agrees_with_float64_near_minus_z():
    """Near n = -z the basis is evaluated without the cancellation in 1 + n_z: float32 and float64 give the same
    friction-pyramid edges (it used to switch to the fixed fallback within 1.5 degrees of -z in float32 only)."""
    rng = np.random.default_rng(7)
    ang = np.concatenate([10.0 ** rng.uniform(-9, -1, 300), [2.0e-4, 1.0e-3, 0.026]])  # polar distance from -z
    phi = rng.uniform(0, 2 * np.pi, ang.size)
    n = np.stack([np.sin(ang) * np.cos(phi), np.sin(ang) * np.sin(phi), -np.cos(ang)], -1)
    o64, t64 = (np.asarray(a) for a in mq.tangent_basis(jnp.asarray(n)))
    o32, t32 = (np.asarray(a, np.float64) for a in mq.tangent_basis(jnp.asarray(n, jnp.float32)))
    np.testing.assert_allclose(o32, o64, atol=2e-6)
    np.testing.assert_allclose(t32, t64, atol=2e-6)
    for o, t in ((o64, t64), (o32, t32)):  # orthonormal and right handed in both precisions
        tol = 1e-12 if o is o64 else 2e-6
        np.testing.assert_allclose(np.einsum("ij,ij->i", o, n), 0, atol=tol)
        np.testing.assert_allclose(np.linalg.norm(o, axis=1), 1, atol=tol)
        np.testing.assert_allclose(np.cross(o, t), n, atol=tol)
    # so the wrench sets, and their epsilon, agree across precisions for a grasp with such a contact
    P = np.array([[0.05, 0.0, 0.1], [-0.05, 0.04, -0.1], [0.0, -0.06, 0.0]])
    N = np.array([[0.0, 1.2e-4, -1.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    ws64, ws32 = (mq.primitive_wrenches(mq.ContactSet.create(jnp.asarray(P, dt), jnp.asarray(N, dt), jnp.asarray(0.8, dt)))
                  for dt in (jnp.float64, jnp.float32))
    np.testing.assert_allclose(np.asarray(ws32.w, np.float64), np.asarray(ws64.w), atol=1e-6)
    assert abs(float(mq.epsilon(ws64)) - float(mq.epsilon(ws32))) < 1e-5


def test_mask_propagation_and_contact_index():
    P = np.array([[[1.0, 0, 0], [0, 1, 0], [9, 9, 9]]])
    N = np.array([[[-1.0, 0, 0], [0, -1, 0], [0, 0, 1]]])
    cs = mq.ContactSet.create(P, N, 0.4, np.array([[True, True, False]]))
    ws = mq.primitive_wrenches(cs, n_edges=5)
    assert ws.w.shape == (1, 15, 6)
    assert np.asarray(ws.mask).tolist() == [[True] * 10 + [False] * 5]
    assert np.asarray(ws.contact_index).tolist() == sum([[j] * 5 for j in range(3)], [])
    # (3.20): the masked far contact does not set lambda
    assert float(ws.torque_scale[0]) == pytest.approx(1.0)


def test_torque_scale_rule_and_explicit():
    rng = np.random.default_rng(2)
    P = rng.normal(size=(3, 4, 3))
    N = np.tile([0.0, 0, 1], (3, 4, 1))
    cs = mq.ContactSet.create(P, N, 0.5)
    ws = mq.primitive_wrenches(cs, n_edges=4)
    np.testing.assert_allclose(np.asarray(ws.torque_scale), np.linalg.norm(P, axis=-1).max(-1), rtol=1e-14)
    ws2 = mq.primitive_wrenches(cs, n_edges=4, torque_scale=np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(np.asarray(ws2.torque_scale), [1, 2, 3])
    np.testing.assert_allclose(np.asarray(ws2.w[1, :, 3:]) * 2.0, np.asarray(ws.w[1, :, 3:]) * float(ws.torque_scale[1]),
                               atol=1e-13)
    verts = rng.normal(size=(100, 3))
    lam = mq.max_radius_torque_scale(jnp.asarray(verts))
    assert float(lam) == pytest.approx(np.linalg.norm(verts, axis=1).max())


def test_soft_finger_torsion_wrenches():
    cs = mq.ContactSet.create([[0.0, 0, 0]], [[0.0, 0, -1]], 0.5, mu_t=0.02)  # at the origin: c x v = 0
    ws = mq.primitive_wrenches(cs, n_edges=4, contact_model="soft", torque_scale=1.0)
    assert ws.w.shape == (8, 6)
    w = np.asarray(ws.w)
    hard = np.asarray(mq.primitive_wrenches(cs, n_edges=4, torque_scale=1.0).w)
    # every HF edge with the largest torsion of either sense about n (m_n = +-mu_t along n)
    np.testing.assert_allclose(w[:4, :3], hard[:, :3], atol=1e-15)
    np.testing.assert_allclose(w[4:, :3], hard[:, :3], atol=1e-15)
    np.testing.assert_allclose(w[:4, 3:], np.tile([0, 0, -0.02], (4, 1)), atol=1e-15)
    np.testing.assert_allclose(w[4:, 3:], np.tile([0, 0, 0.02], (4, 1)), atol=1e-15)
    unit = np.asarray(mq.primitive_wrenches(cs, n_edges=4, contact_model="soft", torque_scale=1.0,
                                            edge_norm="unit").w)
    np.testing.assert_allclose(np.abs(unit[:, 5]) / -unit[:, 2], 0.02, rtol=1e-12)  # |m_n| = mu_t f_n on unit edges
    with pytest.raises(InputError, match="mu_t"):
        mq.primitive_wrenches(mq.ContactSet.create([[0.0, 0, 1]], [[0.0, 0, -1]], 0.5), contact_model="soft")


def test_soft_finger_cone_is_table_3_1_set():
    """The SF wrenches' cone is Table 3.1's set, friction and torsion limited independently (HiGHS membership):
    a contact force at f_n = 1 with tangential part t and torsion m_n is in the cone iff t lies in the
    linearised friction polygon (3.2) and |m_n| <= mu_t."""
    mu, mu_t, m = 0.6, 0.015, 8
    p = np.array([0.03, -0.02, 0.05])
    n = np.array([0.2, -0.3, -1.0])
    n /= np.linalg.norm(n)
    cs = mq.ContactSet.create([p], [n], mu, mu_t=mu_t)
    ws = np.asarray(mq.primitive_wrenches(cs, n_edges=m, contact_model="soft", torque_scale=1.0).w)
    assert ws.shape == (2 * m, 6)
    e1, e2 = (np.asarray(b)[0] for b in mq.tangent_basis(jnp.asarray(n[None])))
    ang = 2 * np.pi * np.arange(m) / m
    poly = mu * np.stack([np.cos(ang), np.sin(ang)], 1)  # the polygon's vertices in (e1, e2)

    def in_polygon(t):  # inside conv(poly): on the inner side of every edge
        a, b = poly, np.roll(poly, -1, axis=0)
        cross = (b[:, 0] - a[:, 0]) * (t[1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (t[0] - a[:, 0])
        return bool(np.all(cross >= -1e-12))

    def in_cone(t, mn):
        f = n + t[0] * e1 + t[1] * e2
        target = np.concatenate([f, np.cross(p, f) + mn * n])
        res = linprog(np.zeros(2 * m), A_eq=ws.T, b_eq=target, bounds=[(0, None)] * (2 * m), method="highs")
        return res.status == 0

    rng = np.random.default_rng(0)
    verdicts = []
    for _ in range(60):
        t = rng.uniform(-1.2 * mu, 1.2 * mu, 2)
        mn = rng.uniform(-1.5 * mu_t, 1.5 * mu_t)
        expect = in_polygon(t) and abs(mn) <= mu_t
        verdicts.append(expect)
        assert in_cone(t, mn) == expect, (t, mn)
    assert 10 <= sum(verdicts) <= 50  # both sides sampled
    # the corners: full tangential friction along an edge together with the full torsion (outside the coupled
    # hull of the HF edges and the two axis torsions)
    assert in_cone(poly[3], mu_t) and in_cone(0.999 * poly[5], -mu_t)
    assert not in_cone(poly[3], 1.02 * mu_t)


def test_concat_wrenches_pairs_and_contact_index():
    cs1 = mq.ContactSet.create(np.ones((2, 3, 3)), np.tile([0.0, 0, 1], (2, 3, 1)), 0.5)
    cs2 = mq.ContactSet.create(np.ones((4, 2, 3)), np.tile([0.0, 1, 0], (4, 2, 1)), 1.0)
    ws1 = mq.primitive_wrenches(cs1, n_edges=4, torque_scale=2.0)
    ws2 = mq.primitive_wrenches(cs2, n_edges=4, torque_scale=2.0)
    a = ws1
    pair = mq.concat_wrenches([
        mq.WrenchSet(w=a.w[:, None], mask=a.mask[:, None], contact_index=a.contact_index,
                     torque_scale=a.torque_scale[:, None], n_contacts=a.n_contacts),
        mq.WrenchSet(w=ws2.w[None], mask=ws2.mask[None], contact_index=ws2.contact_index,
                     torque_scale=ws2.torque_scale[None], n_contacts=ws2.n_contacts),
    ])
    assert pair.w.shape == (2, 4, 20, 6) and pair.n_contacts == 5
    assert np.asarray(pair.contact_index).tolist() == sum([[j] * 4 for j in range(5)], [])
    np.testing.assert_array_equal(np.asarray(pair.w[1, 3, 12:]), np.asarray(ws2.w[3]))
    ws3 = mq.primitive_wrenches(cs2, n_edges=4, torque_scale=3.0)
    with pytest.raises(InputError, match="torque scale"):
        mq.concat_wrenches([ws3, ws2])
    with pytest.raises(InputError):
        mq.concat_wrenches([])


def test_bad_inputs():
    cs = mq.ContactSet.create([[1.0, 0, 0]], [[-1.0, 0, 0]], 0.5)
    with pytest.raises(InputError, match="contact_model"):
        mq.primitive_wrenches(cs, contact_model="sticky")
    with pytest.raises(InputError, match="edge_norm"):
        mq.primitive_wrenches(cs, edge_norm="l2")
    with pytest.raises(InputError, match="n_edges"):
        mq.primitive_wrenches(cs, n_edges=2)
    with pytest.raises(InputError, match="torque_scale"):
        mq.primitive_wrenches(cs, torque_scale=-1.0)
    with pytest.raises(InputError, match="torque_scale"):
        mq.primitive_wrenches(cs, torque_scale="graspit")
    with pytest.raises(InputError, match="ContactSet"):
        mq.primitive_wrenches(np.zeros((1, 3)))
    with pytest.raises(InputError, match="finite"):
        mq.ContactSet.create([[np.nan, 0, 0]], [[-1.0, 0, 0]], 0.5)
    with pytest.raises(InputError, match="mu"):
        mq.ContactSet.create([[1.0, 0, 0]], [[-1.0, 0, 0]], -0.1)
    with pytest.raises(InputError, match="normals"):
        mq.ContactSet.create([[1.0, 0, 0]], [[0.0, 0, 0]], 0.5)
    with pytest.raises(InputError, match="points"):
        mq.ContactSet.create([[1.0, 0]], [[0.0, 0]], 0.5)


@pytest.mark.parametrize("shape", [(), (1,), (3, 1, 2)])
def test_batch_shapes_and_dtype(shape):
    rng = np.random.default_rng(3)
    P = rng.normal(size=shape + (3, 3)).astype(np.float32)
    N = rng.normal(size=shape + (3, 3)).astype(np.float32)
    cs = mq.ContactSet.create(P, N, 0.5)
    ws = mq.primitive_wrenches(cs, n_edges=6)
    assert ws.w.shape == shape + (18, 6) and ws.w.dtype == jnp.float32
    assert ws.mask.shape == shape + (18,) and ws.torque_scale.shape == shape
