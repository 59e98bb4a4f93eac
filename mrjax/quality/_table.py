"""QualityTable: a metric over all grasps, pairs or N-tuples (Ch. 3.4)."""

from __future__ import annotations

import jax_dataclasses as jdc
from jaxtyping import Array, Bool, Float


@jdc.pytree_dataclass
class QualityTable:
    """Metric values with flags, shape ``(G,)``, ``(G1, G2)`` or ``(G1, ..., GN)``.

    Attributes:
        value: the cooperative metric (Cε (3.22) or CQ (3.23)); 0 where the
            combined wrench set is not force closure (signed Q-distance may be
            negative there, see ``mrjax.quality.q_distance``).
        force_closure: the combined grasp is force closure.
        valid: (3.21) every robot's own grasp is force closure.
        certified: the exact kernel certified the value (False only on buffer
            overflow; such cells are recomputed on the host by the public API).
        metric: static metric name.
    """

    value: Float[Array, "*grid"]
    force_closure: Bool[Array, "*grid"]
    valid: Bool[Array, "*grid"]
    certified: Bool[Array, "*grid"]
    metric: jdc.Static[str] = "epsilon"

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.value.shape)
