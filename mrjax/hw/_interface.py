"""The arm interface of mrjax.hw and the combinator that presents arms as one robot.

The dissertation's experiments (Ch. 8.4) ran a Kinova Jaco and a KUKA LWR4+
through a ros_control hardware plugin that abstracted "the two systems as a
single robot" and talked to each arm's native low-level controller at 100 Hz.
:class:`CombinedArm` is that abstraction: any number of :class:`ArmInterface`
backends behind one joint vector.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from mrjax._errors import InputError


@dataclass(frozen=True)
class JointState:
    """One reading of an arm's joints.

    Attributes:
        q: ``(n,)`` joint positions [rad].
        qdot: ``(n,)`` joint velocities [rad/s].
        stamp: time of the reading [s] on the loop's clock (monotonic).
    """

    q: np.ndarray
    qdot: np.ndarray
    stamp: float


@runtime_checkable
class ArmInterface(Protocol):
    """What the fixed-rate loop needs from an arm backend.

    Attributes:
        name: backend name.
        n_dof: number of joints.
        q_min, q_max: ``(n,)`` joint limits [rad].
        qdot_max: ``(n,)`` joint speed limits [rad/s].
    """

    name: str
    n_dof: int
    q_min: np.ndarray
    q_max: np.ndarray
    qdot_max: np.ndarray

    def read(self) -> JointState:
        """Latest joint state."""

    def command_velocity(self, qdot: np.ndarray) -> None:
        """Send a joint velocity command ``(n,)`` [rad/s]."""

    def stop(self) -> None:
        """Bring the arm to rest (zero velocity); must be safe to call repeatedly."""


class CombinedArm:
    """Several arms presented as one robot: joint vectors concatenated in order.

    The combined reading's stamp is the *oldest* of the parts' stamps, so the
    loop's watchdog trips when any single arm's state goes stale.
    """

    def __init__(self, arms: Sequence[ArmInterface], name: str | None = None):
        arms = list(arms)
        if not arms:
            raise InputError("arms: expected at least one arm backend")
        for i, a in enumerate(arms):
            if not isinstance(a, ArmInterface):
                raise InputError(f"arms[{i}]: expected an ArmInterface (read, command_velocity, stop, limits), got {type(a).__name__}")
        self.arms = arms
        self.name = name or "+".join(a.name for a in arms)
        self.sizes = [int(a.n_dof) for a in arms]
        self.n_dof = int(sum(self.sizes))
        self._splits = np.cumsum(self.sizes)[:-1]
        self.q_min = np.concatenate([np.asarray(a.q_min, float) for a in arms])
        self.q_max = np.concatenate([np.asarray(a.q_max, float) for a in arms])
        self.qdot_max = np.concatenate([np.asarray(a.qdot_max, float) for a in arms])

    def read(self) -> JointState:
        states = [a.read() for a in self.arms]
        return JointState(
            q=np.concatenate([s.q for s in states]),
            qdot=np.concatenate([s.qdot for s in states]),
            stamp=min(s.stamp for s in states),
        )

    def command_velocity(self, qdot: np.ndarray) -> None:
        qdot = np.asarray(qdot, float)
        if qdot.shape != (self.n_dof,):
            raise InputError(f"qdot: expected shape ({self.n_dof},), got {qdot.shape}")
        for a, part in zip(self.arms, np.split(qdot, self._splits)):
            a.command_velocity(part)

    def stop(self) -> None:
        errors = []
        for a in self.arms:  # stop every arm even if one fails
            try:
                a.stop()
            except Exception as e:  # noqa: BLE001
                errors.append(e)
        if errors:
            raise errors[0]
