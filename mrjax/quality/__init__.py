"""Grasp quality (dissertation Ch. 3): contact models, wrench spaces, metrics."""

from mrjax.quality._containers import ContactSet, WrenchSet
from mrjax.quality._epa import DEFAULT_BUFFERS, SAFE_BUFFERS, Buffers
from mrjax.quality._epsilon import (
    EpsilonResult,
    epsilon,
    epsilon_info,
    epsilon_kernel,
    force_closure,
)
from mrjax.quality._wrenches import (
    concat_wrenches,
    friction_cone_edges,
    max_radius_torque_scale,
    primitive_wrenches,
    tangent_basis,
)

__all__ = [
    "Buffers",
    "ContactSet",
    "DEFAULT_BUFFERS",
    "SAFE_BUFFERS",
    "EpsilonResult",
    "WrenchSet",
    "concat_wrenches",
    "epsilon",
    "epsilon_info",
    "epsilon_kernel",
    "force_closure",
    "friction_cone_edges",
    "max_radius_torque_scale",
    "primitive_wrenches",
    "tangent_basis",
]

# Tables, Q-distance and tasks (added by the lead; keep below the kernel exports).
from mrjax.quality._lp import LPSolution, solve_lp, solve_lp_batch  # noqa: E402
from mrjax.quality._qdistance import QDistanceInfo, check_q_vertices, q_distance, q_distance_info  # noqa: E402
from mrjax.quality._tables import pair_table, single_table, sorted_combinations, tuple_table, tuple_tables  # noqa: E402
from mrjax.quality._table import QualityTable  # noqa: E402
from mrjax.quality._tasks import (  # noqa: E402
    DEFAULT_BASE_RADIUS,
    TASK_NAMES,
    Task,
    cross_polytope,
    load_task,
    task_q_set,
    task_wrenches,
)


def list_tasks() -> list[str]:
    """Names of the tasks T1-T6 of Experiment 2 (data/tasks)."""
    return list(TASK_NAMES)


__all__ += [
    "DEFAULT_BASE_RADIUS",
    "LPSolution",
    "check_q_vertices",
    "cross_polytope",
    "solve_lp",
    "solve_lp_batch",
    "task_q_set",
    "task_wrenches",
    "QDistanceInfo",
    "QualityTable",
    "TASK_NAMES",
    "Task",
    "list_tasks",
    "load_task",
    "pair_table",
    "q_distance",
    "q_distance_info",
    "single_table",
    "sorted_combinations",
    "tuple_table",
    "tuple_tables",
]
