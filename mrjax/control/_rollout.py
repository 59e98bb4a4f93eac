"""Rollouts of the controller as one ``lax.scan`` (kinematic integration q <- q + qdot dt).

Written for one problem; batch over initial states, references or parameters with
``jax.vmap`` (the step inside is compiled once for the whole scan).
"""

from __future__ import annotations


import jax
import jax.numpy as jnp
import jax_dataclasses as jdc

from mrjax.control._controller import ControlParams, ControlState, DualArm, Reference, StepInfo, step

__all__ = ["Rollout", "rollout", "rollout_jit"]


@jdc.pytree_dataclass
class Rollout:
    """A simulated run.

    Attributes:
        q: ``(T + 1, n_ab)`` joint positions, q[0] the initial state (rad).
        qdot: ``(T, n_ab)`` commanded (= applied) joint velocities (rad/s).
        info: :class:`StepInfo` with a leading ``T`` axis.
        dt: sample time (s).
    """

    q: jax.Array
    qdot: jax.Array
    info: StepInfo
    dt: jdc.Static[float]


def rollout(params: ControlParams, system: DualArm, q0: jax.Array, references: Reference, *, dt: float) -> Rollout:
    """Integrate the kinematic closed loop q_{k+1} = q_k + qdot_k dt over ``references``.

    Args:
        params: :class:`ControlParams`.
        system: :class:`DualArm`.
        q0: ``(n_ab,)`` initial joint positions (rad).
        references: :class:`Reference` whose leaves have a leading time axis ``T``.
        dt: sample time (s), static (e.g. 0.01 for the 100 Hz of Ch. 8.4).

    Returns:
        :class:`Rollout`.

    >>> from mrjax import control as mc
    >>> case = mc.planar_case("I", duration=1.0)
    >>> r = mc.rollout(case.params, case.system, case.q0, case.references, dt=case.dt)
    >>> r.q.shape
    (101, 6)
    """

    def body(q, ref):
        qdot, info = step(params, ControlState(q=q), ref, system=system)
        return q + dt * qdot, (q, qdot, info)

    q_end, (qs, qdot, info) = jax.lax.scan(body, q0, references)
    q = jnp.concatenate([qs, q_end[None, :]], axis=0)
    return Rollout(q=q, qdot=qdot, info=info, dt=dt)


rollout_jit = jax.jit(rollout, static_argnames=("dt",))
