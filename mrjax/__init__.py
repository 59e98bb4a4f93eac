"""mrjax: cooperative grasping and manipulation by heterogeneous robots, in JAX.

Subpackages (import what you need; nothing here touches global JAX config):

- ``mrjax.quality``       contact models, wrench spaces, epsilon, Q-distance (Ch. 3)
- ``mrjax.models``        hands, objects, arms (data/)
- ``mrjax.planning``      grasp hypothesis planners (Ch. 5.1)
- ``mrjax.sim``           MJX grasp closing, hand-hand collisions (Ch. 5.1, 6.2)
- ``mrjax.coordination``  CZ, DIB, DI, DA, DE, SDIB, SDI, SDA, SDE (Ch. 4-5)
- ``mrjax.kinematics``    FK, Jacobians, relative Jacobian, IK (Ch. 7)
- ``mrjax.control``       task-priority cooperative controller (Ch. 8)
- ``mrjax.hw``            fixed-rate loop for real arms (Ch. 8.4)

``mrjax.enable_compilation_cache()`` opts in to JAX's persistent compilation cache
(global JAX config, only when called; the ``mrjax`` command line calls it).
"""

from mrjax._cache import enable_compilation_cache
from mrjax._errors import FormatError, InputError, MrjaxError, NotCertifiedError

__version__ = "0.1.0"

__all__ = ["MrjaxError", "InputError", "FormatError", "NotCertifiedError", "enable_compilation_cache", "__version__"]
