"""RRT-Connect with shortcuts (mrjax.planning.rrt_connect) on configuration spaces whose obstacles are known in
closed form: every returned path is checked independently against the exact obstacle geometry, at the planner's
resolution (clear) and 5x finer (a path may cut an obstacle's corner between two checked configurations, by less
than the resolution: clear of the obstacle shrunk by the resolution)."""

from __future__ import annotations

import numpy as np
import pytest

from mrjax._errors import InputError
from mrjax.planning import interpolate, path_length, rrt_connect, shortcut

LO, HI = np.zeros(2), np.ones(2)


def _wall(gap_lo: float, gap_hi: float, x0: float = 0.45, x1: float = 0.55):
    """A wall x in [x0, x1] across the unit square, open for y in (gap_lo, gap_hi)."""

    def collides(q):
        q = np.asarray(q)
        return (q[:, 0] >= x0) & (q[:, 0] <= x1) & ~((q[:, 1] > gap_lo) & (q[:, 1] < gap_hi))

    return collides


def _dense_free(path, collides, resolution):
    pts = np.concatenate([interpolate(a, b, resolution) for a, b in zip(path[:-1], path[1:])])
    return not collides(pts).any()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_path_through_a_narrow_gap_is_collision_free(seed):
    """A wall with a gap 0.08 wide (the straight segment is blocked): the path starts and ends where asked, stays
    in the box, and every configuration on it, checked 5x finer than the planner did, is clear of the wall."""
    collides = _wall(0.80, 0.88)
    start, goal = np.array([0.1, 0.2]), np.array([0.9, 0.2])
    assert collides(interpolate(start, goal, 0.01)).any()
    plan = rrt_connect(collides, start, goal, LO, HI, step=0.1, resolution=0.01, max_iters=5000, seed=seed)
    assert plan.found and plan.iterations > 0 and plan.checks > 0
    p = plan.path
    np.testing.assert_array_equal(p[0], start)
    np.testing.assert_array_equal(p[-1], goal)
    assert np.all(p >= LO) and np.all(p <= HI)
    assert _dense_free(p, collides, 0.01)
    assert _dense_free(p, _wall(0.80 - 0.01, 0.88 + 0.01, 0.45 + 0.01, 0.55 - 0.01), 0.002)
    # the path goes through the gap: it crosses x = 0.5 at a height within the opening
    k = np.nonzero(np.diff(np.sign(p[:, 0] - 0.5)))[0][0]
    t = (0.5 - p[k, 0]) / (p[k + 1, 0] - p[k, 0])
    assert 0.80 < p[k, 1] + t * (p[k + 1, 1] - p[k, 1]) < 0.88
    # no shorter than the shortest path through the gap's lower corners (a lower bound on any feasible path)
    c0, c1 = np.array([0.45, 0.80]), np.array([0.55, 0.80])
    assert path_length(p) >= np.linalg.norm(c0 - start) + 0.1 + np.linalg.norm(goal - c1) - 1e-9
    # deterministic given the seed
    again = rrt_connect(collides, start, goal, LO, HI, step=0.1, resolution=0.01, max_iters=5000, seed=seed)
    np.testing.assert_array_equal(again.path, p)


def test_straight_segment_and_unreachable_goals():
    free = lambda q: np.zeros(len(q), bool)  # noqa: E731
    plan = rrt_connect(free, [0.1, 0.1], [0.9, 0.9], LO, HI)
    assert plan.found and plan.iterations == 0 and plan.path.shape == (2, 2)
    # the goal walled in by a ring: no path, within the iteration budget
    ring = lambda q: np.abs(np.linalg.norm(np.asarray(q) - 0.7, axis=1) - 0.15) < 0.03  # noqa: E731
    plan = rrt_connect(ring, [0.1, 0.1], [0.7, 0.7], LO, HI, step=0.05, resolution=0.01, max_iters=300)
    assert not plan.found and plan.iterations == 300 and plan.nodes > 2
    # a start (or goal) in collision: no path, no search
    wall = _wall(0.8, 0.9)
    plan = rrt_connect(wall, [0.5, 0.2], [0.9, 0.2], LO, HI)
    assert not plan.found and plan.iterations == 0


def test_seven_dimensional_box_obstacle():
    """7 joints, a box obstacle in the middle of the joint box: the path clears it at the planner's resolution,
    and by 5x finer checks never enters it deeper than the resolution."""
    lo, hi = -np.ones(7), np.ones(7)
    h = np.array([0.4, 0.4, 0.4, 2.0, 2.0, 2.0, 2.0])  # a slab in the first three joints, all of the rest

    def box(q, shrink=0.0):
        return np.all(np.abs(np.asarray(q)) < h - shrink, axis=1)

    start, goal = -0.8 * np.ones(7), 0.8 * np.ones(7)
    start[3:], goal[3:] = 0.0, 0.0
    plan = rrt_connect(box, start, goal, lo, hi, step=0.3, resolution=0.05, max_iters=3000, seed=4)
    assert plan.found
    assert _dense_free(plan.path, box, 0.05)
    assert _dense_free(plan.path, lambda q: box(q, 0.05), 0.01)


def test_shortcut_keeps_ends_never_lengthens_and_stays_free():
    collides = _wall(0.80, 0.88)
    rng = np.random.default_rng(0)
    # a wandering but collision-free path: through the gap with random detours on both sides
    left = np.column_stack([np.linspace(0.1, 0.4, 8), rng.uniform(0.05, 0.95, 8)])
    right = np.column_stack([np.linspace(0.6, 0.9, 8), rng.uniform(0.05, 0.95, 8)])
    path = np.concatenate([left, [[0.44, 0.84], [0.56, 0.84]], right])
    assert _dense_free(path, collides, 0.002)
    short = shortcut(path, collides, resolution=0.002, iters=300)
    np.testing.assert_array_equal(short[0], path[0])
    np.testing.assert_array_equal(short[-1], path[-1])
    assert path_length(short) < path_length(path) and len(short) < len(path)
    assert _dense_free(short, collides, 0.0005)


def test_bad_inputs_raise():
    free = lambda q: np.zeros(len(q), bool)  # noqa: E731
    with pytest.raises(InputError, match="q_goal"):
        rrt_connect(free, [0.1, 0.1], [0.5], LO, HI)
    with pytest.raises(InputError, match="q_start"):
        rrt_connect(free, [1.5, 0.1], [0.5, 0.5], LO, HI)
    with pytest.raises(InputError, match="q_start"):
        rrt_connect(free, [np.nan, 0.1], [0.5, 0.5], LO, HI)
    with pytest.raises(InputError, match="q_min"):
        rrt_connect(free, [0.1, 0.1], [0.5, 0.5], HI, LO)
    with pytest.raises(InputError, match="resolution"):
        rrt_connect(free, [0.1, 0.1], [0.5, 0.5], LO, HI, step=0.1, resolution=0.2)
    with pytest.raises(InputError, match="step"):
        rrt_connect(free, [0.1, 0.1], [0.5, 0.5], LO, HI, step=0.0)
    with pytest.raises(InputError, match="max_iters"):
        rrt_connect(free, [0.1, 0.1], [0.5, 0.5], LO, HI, max_iters=-1)
    with pytest.raises(InputError, match="collides"):
        rrt_connect(lambda q: np.zeros(3, bool), [0.1, 0.1], [0.5, 0.5], LO, HI)
