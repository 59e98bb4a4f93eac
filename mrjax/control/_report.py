"""Metrics and figures of the Ch. 8 reproductions (matplotlib with the Agg backend)."""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import jax_dataclasses as jdc
import numpy as np

from mrjax.control._cases import Case
from mrjax.control._rollout import Rollout, rollout_jit

__all__ = ["run_case", "case_metrics", "plot_planar", "plot_dual"]


def run_case(case: Case, *, avoidance: bool = True) -> Rollout:
    """Roll out ``case`` (``avoidance=False`` sets H = 0, the dissertation's "without" runs)."""
    p = case.params if avoidance else jdc.replace(case.params, H=jnp.zeros_like(case.params.H))
    return rollout_jit(p, case.system, case.q0, case.references, dt=case.dt)


def case_metrics(case: Case, run: Rollout) -> dict:
    """Scalar summary: limit margins, task errors, velocity continuity (SI units)."""
    sysm = case.system
    lim = sysm.limits
    q = np.asarray(run.q)
    act = np.asarray(lim.active)
    alpha = np.minimum(q - np.asarray(lim.q_min), np.asarray(lim.q_max) - q)
    rr, ra = np.asarray(sysm.rows_r), np.asarray(sysm.rows_a)
    e_r, e_a = np.asarray(run.info.e_r), np.asarray(run.info.e_a)
    pos_r = [i for i in rr if i < 3]
    rot_r = [i for i in rr if i >= 3]
    pos_a = [i for i in ra if i < 3]
    qd = np.asarray(run.qdot)
    w = np.asarray(run.info.w)
    out = {
        "case": case.name,
        "projector": sysm.projector,
        "activation": sysm.activation,
        "hierarchy": sysm.hierarchy,
        "steps": int(qd.shape[0]),
        "dt_s": case.dt,
        "min_margin_rad": {f"q{j}": float(alpha[:, j].min()) for j in np.flatnonzero(act)},
        "limit_crossed": bool(act.any() and (alpha[:, act].min() < 0)),
        "max_rel_pos_err_m": float(np.linalg.norm(e_r[:, pos_r], axis=1).max()) if pos_r else 0.0,
        "max_rel_rot_err_rad": float(np.abs(e_r[:, rot_r]).max()) if rot_r else 0.0,
        "max_track_err_m": float(np.linalg.norm(e_a[:, pos_a], axis=1).max()),
        "final_track_err_m": float(np.linalg.norm(e_a[-1, pos_a])),
        "max_qdot_rad_s": float(np.abs(qd).max()),
        "max_dqdot_per_step_rad_s": float(np.abs(np.diff(qd, axis=0)).max()),
        "max_jerk_rad_s3": float(np.abs(np.diff(qd, n=2, axis=0)).max() / case.dt**2),
        "avoidance_active_s": float((w.max(axis=1) > 0).sum() * case.dt),
        "fault": bool(np.asarray(run.info.fault).any()),
    }
    return out


def _ee_world(case: Case, q):
    from mrjax import kinematics as mk

    s = case.system
    Ta = np.asarray(mk.forward_kinematics(s.arm_a, jnp.asarray(q[:, : s.n_a])))
    Tb = np.asarray(mk.forward_kinematics(s.arm_b, jnp.asarray(q[:, s.n_a :])))
    return np.einsum("ij,bjk->bik", np.asarray(s.T_world_ba), Ta)[:, :3, 3], np.einsum("ij,bjk->bik", np.asarray(s.T_world_bb), Tb)[:, :3, 3]


def _save(fig, path: Path) -> Path:
    from mrjax._io import atomic_save_figure

    return atomic_save_figure(fig, path, dpi=110, bbox_inches="tight")


def plot_planar(case: Case, runs: dict, out: Path) -> list[Path]:
    """Figs. 8.3-8.5 for a planar case: joint space (q1-q2), Cartesian paths, joint velocities.

    ``runs`` maps a label (e.g. "with avoidance") to a :class:`Rollout`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    lim = case.system.limits
    paths = []
    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (i, j, arm) in zip(axs, [(0, 1, "A"), (3, 4, "B")]):
        for label, r in runs.items():
            q = np.asarray(r.q)
            ax.plot(q[:, i], q[:, j], label=label)
        for k in (i, j):
            if bool(lim.active[k]):
                lo = float(lim.q_min[k])
                b = float(case.params.beta[k])
                f = ax.axvline if k == i else ax.axhline
                f(lo, color="r", ls="-", lw=1, label=f"q_L ({arm}{k % 3 + 1})")
                f(lo + b, color="g", ls=":", lw=1, label=f"q_T ({arm}{k % 3 + 1})")
        ax.set_xlabel(f"q_{arm}1 (rad)")
        ax.set_ylabel(f"q_{arm}2 (rad)")
        ax.set_title(f"Case {case.name}: manipulator {arm} joint space (cf. Fig. 8.3)")
        ax.legend(fontsize=7)
    paths.append(_save(fig, out / f"case_{case.name}_joint_space.png"))

    fig, ax = plt.subplots(figsize=(6, 4))
    p_d = np.asarray(case.references.T_ba_ae[:, :3, 3]) + np.asarray(case.system.T_world_ba[:3, 3])[None, :]
    ax.plot(p_d[:, 0], p_d[:, 1], "k--", label="A desired")
    for label, r in runs.items():
        pa, pb = _ee_world(case, np.asarray(r.q))
        ax.plot(pa[:, 0], pa[:, 1], label=f"A {label}")
        ax.plot(pb[:, 0], pb[:, 1], label=f"B {label}")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    ax.set_title(f"Case {case.name}: Cartesian paths (cf. Fig. 8.4)")
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / f"case_{case.name}_paths.png"))

    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for label, r in runs.items():
        t = np.arange(r.qdot.shape[0]) * case.dt
        for ax, (k, name) in zip(axs, [(1, "q_A2"), (3, "q_B1")]):
            ax.plot(t, np.asarray(r.qdot)[:, k], label=f"qdot {label}")
            ax.plot(t, np.asarray(r.info.qdot_plus)[:, k], ls=":", label=f"qdot+ {label}")
            ax.set_ylabel(f"{name} (rad/s)")
    axs[0].legend(fontsize=7)
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"Case {case.name}: commanded and repulsive joint velocities (cf. Fig. 8.5)")
    paths.append(_save(fig, out / f"case_{case.name}_velocities.png"))
    return paths


def plot_dual(case: Case, runs: dict, out: Path) -> list[Path]:
    """Figs. 8.7-8.9 for a Jaco + LWR4+ case: A's path, tracking and relative errors, limited joints."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    paths = []
    fig, ax = plt.subplots(figsize=(5, 5))
    p_d = np.asarray(case.references.T_ba_ae[:, :3, 3])
    ax.plot(p_d[:, 0], p_d[:, 1], "k--", label="desired")
    for label, r in runs.items():
        pa, _ = _ee_world(case, np.asarray(r.q))
        ax.plot(pa[:, 0], pa[:, 1], label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Case {case.name}: Jaco end effector (cf. Fig. 8.7)")
    ax.legend(fontsize=7)
    paths.append(_save(fig, out / f"case_{case.name}_path.png"))

    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for label, r in runs.items():
        t = np.arange(r.qdot.shape[0]) * case.dt
        axs[0].plot(t, 1e3 * np.linalg.norm(np.asarray(r.info.e_a)[:, :3], axis=1), label=label)
        axs[1].plot(t, 1e3 * np.linalg.norm(np.asarray(r.info.e_r)[:, :3], axis=1), label=label)
    axs[0].set_ylabel("tracking error (mm)")
    axs[1].set_ylabel("relative position error (mm)")
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"Case {case.name}: cooperative performance (cf. Fig. 8.8)")
    axs[0].legend(fontsize=7)
    paths.append(_save(fig, out / f"case_{case.name}_errors.png"))

    lim = case.system.limits
    act = np.flatnonzero(np.asarray(lim.active))
    if act.size:
        fig, axs = plt.subplots(len(act), 1, figsize=(8, 2.5 * len(act)), squeeze=False)
        for ax, k in zip(axs[:, 0], act):
            for label, r in runs.items():
                t = np.arange(r.q.shape[0]) * case.dt
                ax.plot(t, np.asarray(r.q)[:, k], label=label)
            lo, hi, b = float(lim.q_min[k]), float(lim.q_max[k]), float(case.params.beta[k])
            qk = np.concatenate([np.asarray(r.q)[:, k] for r in runs.values()])
            span_lo, span_hi = qk.min() - 0.1, qk.max() + 0.1
            for v, st in ((lo, "-"), (hi, "-"), (lo + b, ":"), (hi - b, ":")):
                if span_lo <= v <= span_hi:
                    ax.axhline(v, color="r" if st == "-" else "g", ls=st, lw=1)
            name = f"q_A{k + 1}" if k < case.system.n_a else f"q_B{k - case.system.n_a + 1}"
            ax.set_ylabel(f"{name} (rad)")
            ax.set_ylim(span_lo, span_hi)
        axs[0, 0].legend(fontsize=7)
        axs[0, 0].set_title(f"Case {case.name}: limited joints (cf. Fig. 8.9)")
        axs[-1, 0].set_xlabel("t (s)")
        paths.append(_save(fig, out / f"case_{case.name}_joints.png"))
    return paths
