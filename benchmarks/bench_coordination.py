"""Coordination decisions: all nine approaches given the tables (Ch. 4.3, Ch. 6.3).

The dissertation reports 2-20 ms for the on-line decisions of Object 3 (395 hypotheses).
Rows: the jitted nine-approach kernel (``plan_all``'s kernel) for two robots with
|G| = 395, against a vectorised NumPy implementation of the same nine approaches run
in the same process (checked to give the same choices); and three robots with
|G| = 100 each (10^6 triples) given the (G, G, G) tensors.
"""

from __future__ import annotations

import numpy as np

from benchmarks._harness import Rows, timeit


def _random_tables(rng, sizes, dtype):
    from mrjax import coordination as mco

    n = len(sizes)
    single = [rng.random(g).astype(dtype) for g in sizes]
    own = [[rng.random((g,) * m).astype(dtype) for m in range(2, n + 1)] for g in sizes]
    true = rng.random(sizes).astype(dtype)
    coll = {(i, j): rng.random((sizes[i], sizes[j])) < 0.2 for i in range(n) for j in range(i + 1, n)}
    poses = []
    for g in sizes:
        p = np.zeros((g, 7), dtype=dtype)
        p[:, :3] = rng.normal(scale=0.2, size=(g, 3))
        q = rng.normal(size=(g, 4))
        p[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
        poses.append(p)
    return mco.tables_from_arrays(single, own, true, collision=coll, poses=poses)


def _numpy_nine(T, ps, rot_weight):
    """Vectorised NumPy CZ, DIB, DI, DA, DE, SDIB, SDI, SDA, SDE for two robots, exact observation."""
    s1, s2 = T["single"]
    o1, o2 = T["own"]
    f1, f2 = T["own_feasible"]
    feas, true, (p1, p2) = T["feasible"], T["true"], T["poses"]
    m1 = feas.any(axis=1)
    neg = -np.inf

    def amax(score, mask):
        return int(np.argmax(np.where(mask, score, neg)))

    def de(rows):
        srt = -np.sort(-rows, axis=1)
        w = ps * (1 - ps) ** np.arange(rows.shape[1])
        return srt @ (w / w.sum())

    lead = {
        1: {"IB": s1, "I": s1, "A": o1.mean(axis=1), "E": de(o1)},
        2: {"IB": s2, "I": s2, "A": o2.mean(axis=1), "E": de(o2)},
    }

    def nearest(pose):
        d = np.sum((p2[:, :3] - pose[:3]) ** 2, axis=1)
        cos = np.clip(np.abs(p2[:, 3:] @ pose[3:]), 0, 1)
        return int(np.argmin(d + (rot_weight * 2 * np.arccos(cos)) ** 2))

    out = {}
    flat = np.where(feas, true, neg)
    out["CZ"] = list(np.unravel_index(int(np.argmax(flat)), flat.shape))
    for k in ("IB", "I", "A", "E"):
        a1 = amax(lead[1][k], m1)
        z = nearest(p1[a1])
        sc = s2 if k == "IB" else o2[z]
        out["D" + k] = [a1, amax(sc, feas[a1])]
        zs = amax(lead[2][k], f2.any(axis=1))
        sc = s2 if k == "IB" else o2[zs]
        both = f2[zs] & feas[a1]
        out["SD" + k] = [a1, amax(sc, both if both.any() else feas[a1])]
    return out


def run(quick: bool) -> dict:
    import jax
    import jax.numpy as jnp

    from mrjax import coordination as mco
    from mrjax.coordination import _approaches

    rng = np.random.default_rng(0)
    dtype = np.float32
    rows = Rows()
    repeat = 5 if quick else 30
    ps = 0.5

    t2 = _random_tables(rng, (395, 395), dtype)
    err2 = jnp.zeros((2, 2, 6), dtype)

    def kernel2():
        return jax.block_until_ready(_approaches._kernel_all(t2, jnp.asarray(ps, dtype), err2, 0.05))

    T = {
        "single": [np.asarray(s) for s in t2.single],
        "own": [np.asarray(o[0]) for o in t2.own],
        "own_feasible": [np.asarray(o[0]) for o in t2.own_feasible],
        "feasible": np.asarray(t2.feasible),
        "true": np.asarray(t2.true),
        "poses": [np.asarray(p) for p in t2.poses],
    }
    ref = _numpy_nine(T, ps, 0.05)
    got = np.asarray(kernel2()[0])
    agree = all(got[i].tolist() == ref[a] for i, a in enumerate(mco.APPROACHES))
    tk = timeit(kernel2, repeat=repeat, number=3 if quick else 10, warmup=2)
    tn = timeit(lambda: _numpy_nine(T, ps, 0.05), repeat=max(3, repeat // 3), number=1, warmup=1)
    rows.append(dict(what="all nine approaches, 2 robots (jit kernel)", size="|G|=395 (156k pairs)",
                     dtype="float32", figure=tk["median"] * 1e3, unit="ms", baseline=tn["median"] * 1e3,
                     ratio=tn["median"] / tk["median"], note=f"same choices as NumPy: {agree}"))

    def de_only():
        return jax.block_until_ready(
            _approaches._kernel_some(t2, jnp.asarray(ps, dtype), err2, 0.05, approaches=("DE",))
        )

    td = timeit(de_only, repeat=repeat, number=3 if quick else 10, warmup=2)
    rows.append(dict(what="DE alone, 2 robots (jit kernel)", size="|G|=395", dtype="float32",
                     figure=td["median"] * 1e3, unit="ms"))

    from mrjax.coordination._tables import sorted_completions

    own_np = [np.asarray(o[0]) for o in t2.own]
    srt = jax.jit(lambda a, b: (sorted_completions(a), sorted_completions(b)))
    ts = timeit(lambda: jax.block_until_ready(srt(*own_np)), repeat=repeat, number=1, warmup=2)
    rows.append(dict(what="sort once per table: both robots' own rows for DE (jnp.sort)", size="|G|=395",
                     dtype="float32", figure=ts["median"] * 1e3, unit="ms"))

    g3 = 40 if quick else 100
    t3 = _random_tables(rng, (g3, g3, g3), dtype)
    err3 = jnp.zeros((3, 3, 6), dtype)

    def kernel3():
        return jax.block_until_ready(_approaches._kernel_all(t3, jnp.asarray(ps, dtype), err3, 0.05))

    t = timeit(kernel3, repeat=3 if quick else 10, number=1, warmup=1)
    rows.append(dict(what="all nine approaches, 3 robots given the tensors (jit kernel)",
                     size=f"|G|={g3} ({g3 ** 3:.0e} triples)", dtype="float32", figure=t["median"] * 1e3, unit="ms"))
    notes = (
        "Kernel: `mrjax.coordination.plan_all`'s jitted kernel (all nine approaches, exact observation, PS = 0.5; "
        "DE sums every completion exactly, from the row-sorted own tables that `tables_from_arrays` builds once "
        "(`own_sorted`; its cost is the 'sort once per table' row). Baseline: a "
        "vectorised NumPy implementation of the same nine approaches for two robots (full row sort for DE), "
        "checked to return the same choices. Tables are random with 20% pairwise collisions. The dissertation "
        "reports 2-20 ms per decision for 395 hypotheses (Ch. 6.3)."
    )
    return {"title": "Coordination decisions (nine approaches)", "rows": rows, "notes": notes}
