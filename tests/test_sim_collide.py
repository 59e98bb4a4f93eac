"""Hand-hand collisions: exact primitive kernels vs brute force, the (Ga, Gb) matrix vs MuJoCo C."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from mrjax._errors import InputError
from mrjax.models import load_hand
from mrjax.quality._containers import ContactSet
from mrjax.sim import GraspSet, hand_collisions, hand_gaps
from mrjax.sim._collide import box_box_separation, segment_box_distance, segment_distance

from _sim_helpers import c_hands_collide, quat_from_z, two_hand_model


def _random_grasps(hand, n, rng, spread=0.12):
    """Palms on a sphere around the object, facing it, with random joints (as closed grasps would be)."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    poses = np.array([np.concatenate([di * rng.uniform(0.02, spread), quat_from_z(-di + 0.3 * rng.normal(size=3))]) for di in d])
    q = rng.uniform(hand.q_lower, hand.q_upper, size=(n, hand.n_joints))
    cs = ContactSet.create(np.zeros((n, 1, 3)), np.tile([0, 0, 1.0], (n, 1, 1)), hand.mu)
    return GraspSet(poses=jnp.asarray(poses), joints=jnp.asarray(q), contacts=cs,
                    preshape=jnp.zeros((n, hand.n_preshape)), ok=jnp.ones(n, bool), embodiment=hand.name)


def test_segment_distance_vs_sampling():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 401)
    for _ in range(20):
        p0, p1, q0, q1 = rng.normal(size=(4, 3))
        if rng.uniform() < 0.3:  # parallel case
            q1 = q0 + (p1 - p0) * rng.uniform(0.2, 2)
        P = p0 + t[:, None] * (p1 - p0)
        Q = q0 + t[:, None] * (q1 - q0)
        brute = np.min(np.linalg.norm(P[:, None] - Q[None], axis=-1))
        got = float(segment_distance(*map(jnp.asarray, (p0, p1, q0, q1))))
        assert got <= brute + 1e-12 and got >= brute - 5e-3


def test_segment_box_and_box_box_vs_sampling():
    rng = np.random.default_rng(1)
    from scipy.spatial.transform import Rotation

    for _ in range(20):
        R = Rotation.random(random_state=rng).as_matrix()
        c, h = rng.normal(size=3) * 0.5, rng.uniform(0.1, 0.5, size=3)
        a, b = rng.normal(size=(2, 3))
        t = np.linspace(0, 1, 2001)
        P = a + t[:, None] * (b - a)
        loc = (P - c) @ R
        brute = np.min(np.linalg.norm(np.maximum(np.abs(loc) - h, 0), axis=1))
        got = float(segment_box_distance(*map(jnp.asarray, (a, b, c, R, h))))
        assert abs(got - brute) < 2e-3 * np.linalg.norm(b - a) + 1e-9
        # box-box: SAT separation > 0 iff sampled points of box 2 never enter box 1 (checked on a grid)
        R2 = Rotation.random(random_state=rng).as_matrix()
        c2, h2 = rng.normal(size=3) * 0.5, rng.uniform(0.1, 0.5, size=3)
        sep = float(box_box_separation(*map(jnp.asarray, (c, R, h, c2, R2, h2))))
        g = np.stack(np.meshgrid(*[np.linspace(-1, 1, 21)] * 3), -1).reshape(-1, 3) * h2
        pts = c2 + g @ R2.T
        inside = np.any(np.all(np.abs((pts - c) @ R) <= h, axis=1))
        if inside:
            assert sep < 0
        if sep > 1e-9:
            assert not inside


def test_collision_matrix_matches_mujoco_c():
    rng = np.random.default_rng(2)
    ha, hb = load_hand("barrett"), load_hand("jaco")
    ga, gb = _random_grasps(ha, 8, rng), _random_grasps(hb, 9, rng)
    gaps = np.asarray(hand_gaps(ha, ga, hb, gb))
    col = np.asarray(hand_collisions(ha, ga, hb, gb))
    assert col.shape == (8, 9) and col.dtype == bool
    np.testing.assert_array_equal(col, gaps < 0)
    m = two_hand_model(ha, hb)
    ref = np.zeros_like(col)
    for i in range(8):
        for j in range(9):
            ref[i, j] = c_hands_collide(
                m, ha, np.asarray(ga.poses[i]), np.asarray(ga.joints[i]), hb, np.asarray(gb.poses[j]), np.asarray(gb.joints[j])
            )
    decided = np.abs(gaps) > 1e-4  # exact ties at touching are either way
    assert 0 < ref.sum() < ref.size  # the sample has both cases
    np.testing.assert_array_equal(col[decided], ref[decided])


def test_collision_errors():
    ha = load_hand("barrett")
    g = _random_grasps(ha, 2, np.random.default_rng(3))
    with pytest.raises(InputError, match="grasps_b"):
        hand_collisions(ha, g, load_hand("jaco"), g)
