"""Grasp hypotheses: the planner's output and the grasp-closing input (Ch. 5.1)."""

from __future__ import annotations

import jax_dataclasses as jdc
from jaxtyping import Array, Float


@jdc.pytree_dataclass
class Hypotheses:
    """G grasp hypotheses of one hand on one object, in the object frame.

    Attributes:
        poses: ``(G, 7)`` palm pose ``T_obj_palm`` as position [m] and unit
            quaternion ``(qw, qx, qy, qz)``; the palm frame is the hand's (see
            ``mrjax.models.Hand``): its approach axis points at the object.
        preshape: ``(G, P)`` pre-shape joint values of the hand (e.g. the
            Barrett spread angle) applied before the approach.
        approach: ``(G, 3)`` unit approach direction in the object frame.
        embodiment: static hand name (``"barrett"``, ``"jaco"``).
        planner: static planner name (``"path"``, ``"primitive"``).
    """

    poses: Float[Array, "G 7"]
    preshape: Float[Array, "G P"]
    approach: Float[Array, "G 3"]
    embodiment: jdc.Static[str]
    planner: jdc.Static[str] = "unknown"

    @property
    def n(self) -> int:
        return int(self.poses.shape[0])
