"""Grasp coordination of N >= 2 heterogeneous robots (dissertation Ch. 4-5).

- :func:`tables_from_arrays` / :func:`quality_tables` build :class:`CoordinationTables`.
- :func:`plan` (one approach) and :func:`plan_all` (all nine in one kernel) decide.
- ``APPROACHES``: CZ (4.1-4.2), DIB, DI, DA, DE (4.3-4.11), SDIB, SDI, SDA, SDE (4.12-4.19).
- :func:`plan_top` (an approach's k best combinations) and :func:`lift_experiment`
  (Ch. 6.2.5: the top grasps of CZ, DI, DA, DE lifted in MuJoCo, M1-M5 beside ε).
- :func:`grasp_reachability` / :func:`reachable_grasps`: which grasps an arm reaches (IK), and
  :func:`constraints_experiment` (Ch. 6.2.2, Table 6.1: two arms, eight object poses);
  :func:`approach_paths`: the arms' collision-free RRT-Connect paths to the grasps (:class:`ArmScene`;
  other robots held still as :class:`FixedArm`, hands included).
"""

from mrjax.coordination._approaches import APPROACHES, Plans, de_weights, plan, plan_all, plan_batch
from mrjax.coordination._constraints import constraints_experiment
from mrjax.coordination._lift import lift_experiment, plan_top
from mrjax.coordination._reach import (ApproachPaths, ArmScene, FixedArm, approach_paths, grasp_reachability,
                                     reachable_grasps)
from mrjax.coordination._observe import ObservationNoise, nearest_hypothesis, sample_observation_noise
from mrjax.coordination._tables import CoordinationTables, permute_robots, quality_tables, tables_from_arrays

__all__ = [
    "APPROACHES",
    "ApproachPaths",
    "ArmScene",
    "CoordinationTables",
    "FixedArm",
    "ObservationNoise",
    "Plans",
    "approach_paths",
    "constraints_experiment",
    "de_weights",
    "grasp_reachability",
    "lift_experiment",
    "nearest_hypothesis",
    "permute_robots",
    "plan",
    "plan_all",
    "plan_batch",
    "plan_top",
    "quality_tables",
    "reachable_grasps",
    "sample_observation_noise",
    "tables_from_arrays",
]
