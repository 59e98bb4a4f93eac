"""Grasp hypothesis planners (Ch. 5.1, Fig. 5.5): the output feeds ``mrjax.sim``.

- :func:`path_planner`: the simple planner, hypotheses along a selective path.
- :func:`primitive_planner`: Miller et al.'s primitive-based planner on an
  automatic box / cylinder / sphere decomposition of the object.
- :func:`rrt_connect`: joint-space motion planning (RRT-Connect with shortcuts) for the arms'
  approach paths (Ch. 6.1, 6.2.2).
"""

from mrjax.planning._hypotheses import Hypotheses
from mrjax.planning._motion import MotionPlan, densify, interpolate, path_length, rrt_connect, shortcut
from mrjax.planning._path import path_directions, path_planner
from mrjax.planning._primitive import decompose, primitive_candidates, primitive_planner

__all__ = ["Hypotheses", "path_planner", "path_directions", "primitive_planner", "primitive_candidates", "decompose",
           "rrt_connect", "shortcut", "MotionPlan", "interpolate", "densify", "path_length"]
