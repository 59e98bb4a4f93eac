"""Grasp closings per second (MuJoCo C serial / all cores / MJX batched) and the hand-hand collision matrix.

The same kinematic auto-grasp (mrjax.sim._close) runs on every back end, so
the figures compare like with like: MuJoCo C on one core is the serial,
GraspIt!-like baseline; ``mujoco-mp`` spreads it over all cores (process
start-up included); MJX runs ``chunk`` hypotheses per jitted, vmapped call
(compile excluded, measured separately). Object: a 6 cm cube given as a
box primitive (the fast MJX path). Hypotheses: random
directions on a 20 cm sphere, approaching the object centre (+-1 cm lateral).
"""

from __future__ import annotations

import os
import time

import jax
import numpy as np

from benchmarks._harness import Rows, timeit


def _objects():
    import trimesh

    class Obj:
        def __init__(self, name, mesh, primitives):
            self.name, self.mesh, self.primitives, self.collision_meshes = name, mesh, primitives, [mesh]

    return [
        Obj("cube", trimesh.creation.box(extents=(0.06, 0.06, 0.06)), [("box", [0.03, 0.03, 0.03], np.eye(4))]),
        Obj("sphere", trimesh.creation.icosphere(3, 0.04), [("sphere", [0.04], np.eye(4))]),
    ]


def _hyps(hand, n, seed=0):
    from mrjax.planning._hypotheses import Hypotheses

    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    a = -d
    z = np.array([0, 0, 1.0])
    v = np.cross(z, a)
    q = np.concatenate([1 + a @ z[:, None], v], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    lateral = np.cross(a, rng.normal(size=(n, 3)))
    lateral *= 0.01 / np.linalg.norm(lateral, axis=1, keepdims=True)
    poses = np.concatenate([0.2 * d + lateral, q], axis=1)
    pre = np.tile(hand.preshapes[list(hand.preshapes)[0]], (n, 1)).reshape(n, hand.n_preshape)
    if hand.n_preshape:
        pre = rng.uniform(0, np.pi / 2, size=(n, hand.n_preshape))
    return Hypotheses(poses=poses, preshape=pre, approach=a, embodiment=hand.name)


def run(quick: bool) -> dict:
    from mrjax.models import load_hand
    from mrjax.sim import close_hands, hand_collisions, n_collision_calls, CloseConfig
    from mrjax.sim._collide import c_hands_collide, two_hand_model

    gpu = jax.devices()[0].platform != "cpu"
    n_c = 8 if quick else 100
    n_mp = 16 if quick else 400
    chunk = 32 if quick else (8192 if gpu else 256)
    n_x = chunk * (1 if quick else (4 if gpu else 2))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)  # pinned: the cores allowed
    dtype = "float64" if jax.config.jax_enable_x64 else "float32"
    rows = Rows()
    notes = []
    closed = {}
    for hand_name in ("barrett", "jaco"):
        hand = load_hand(hand_name)
        for obj in _objects()[:1]:  # one object: every MJX compile costs minutes on CPU
            hc = _hyps(hand, n_c)
            t0 = time.perf_counter()
            close_hands(hand, obj, hc, backend="mujoco")
            c_rate = n_c / (time.perf_counter() - t0)
            what = f"{hand_name} on {obj.name}"
            rows.append(dict(what=f"closings/s, MuJoCo C 1 core, {what}", size=n_c, dtype="float64", figure=c_rate, unit="1/s"))
            hm = _hyps(hand, n_mp, seed=1)
            t0 = time.perf_counter()
            close_hands(hand, obj, hm, backend="mujoco-mp", processes=cores)
            mp_rate = n_mp / (time.perf_counter() - t0)
            rows.append(dict(what=f"closings/s, MuJoCo C {cores} processes, {what}", size=n_mp, dtype="float64", figure=mp_rate,
                             unit="1/s", baseline=c_rate, ratio=mp_rate / c_rate))
            hx = _hyps(hand, n_x, seed=2)
            t0 = time.perf_counter()
            gs = close_hands(hand, obj, hx, backend="mjx", chunk=chunk)
            jax.block_until_ready(gs.contacts.points)
            compile_s = time.perf_counter() - t0
            t = timeit(lambda: jax.block_until_ready(close_hands(hand, obj, hx, backend="mjx", chunk=chunk).contacts.points), repeat=3, warmup=0)
            x_rate = n_x / t["median"]
            rows.append(dict(what=f"closings/s, MJX chunk {chunk}, {what}", size=n_x, dtype=dtype, figure=x_rate, unit="1/s",
                             baseline=c_rate, ratio=x_rate / c_rate))
            rows.append(dict(what=f"MJX first call (compile + run), {what}", size=n_x, dtype=dtype, figure=compile_s, unit="s"))
            notes.append(f"{what}: {float(np.mean(np.asarray(gs.ok))):.0%} of MJX closings ok.")
            closed[hand_name] = gs
    # hand-hand collision matrix
    G = 40 if quick else 400
    ha, hb = load_hand("barrett"), load_hand("jaco")
    G = min(G, n_x)
    take = lambda gs: jax.tree_util.tree_map(lambda x: x[:G], gs)  # noqa: E731  (reuse the timed closings)
    ga, gb = take(closed["barrett"]), take(closed["jaco"])
    jax.block_until_ready(hand_collisions(ha, ga, hb, gb))
    t = timeit(lambda: jax.block_until_ready(hand_collisions(ha, ga, hb, gb)), repeat=3)
    m = two_hand_model(ha, hb)
    n_ref = 200 if quick else 2000
    rng = np.random.default_rng(7)
    idx = rng.integers(0, G, size=(n_ref, 2))
    pa, qa, pb, qb = (np.asarray(x) for x in (ga.poses, ga.joints, gb.poses, gb.joints))
    t0 = time.perf_counter()
    for i, j in idx:
        c_hands_collide(m, ha, pa[i], qa[i], hb, pb[j], qb[j])
    c_pair = (time.perf_counter() - t0) / n_ref
    rows.append(dict(what="hand-hand collision matrix Barrett x Jaco (JAX)", size=f"{G}x{G}", dtype=dtype, figure=t["median"], unit="s",
                     baseline=c_pair * G * G, ratio=c_pair * G * G / t["median"]))
    notes.append(
        f"Collision baseline: MuJoCo C mj_kinematics + mj_collision on a two-hand scene, {n_ref} sampled pairs, "
        f"extrapolated to {G}x{G} (ratio = C time / JAX time). Each closing is {n_collision_calls(CloseConfig())} "
        "kinematics + collision calls (CloseConfig defaults)."
    )
    return {"title": "Grasp closing and hand-hand collisions (mrjax.sim)", "rows": rows, "notes": " ".join(notes)}
