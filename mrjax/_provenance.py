"""What produced a result: library versions, platform and JAX backend, recorded in every results file.

Stored results drift when a dependency changes (MuJoCo's contact solver closes a hand differently from one
release to the next; pyproject.toml leaves the versions open so that users can upgrade), so each written result
says which versions made it. Versions are read from the installed distributions' metadata; nothing is imported
for it except JAX, whose backend is part of the record.
"""

from __future__ import annotations

import platform
import sys
from importlib import metadata

#: distributions whose versions are recorded (those that change a result's numbers)
DISTRIBUTIONS = ("mrjax", "jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy", "scipy", "trimesh")


def provenance() -> dict:
    """Versions of :data:`DISTRIBUTIONS` (None where one is not installed), Python, the platform and
    JAX's default backend and device kind.

    >>> p = provenance()
    >>> sorted(p) == ["backend", "device", "machine", "python", "system", "versions"]
    True
    """
    versions = {}
    for name in DISTRIBUTIONS:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    import jax

    dev = jax.devices()[0]
    return {"versions": versions, "python": sys.version.split()[0], "system": platform.system(),
            "machine": platform.machine(), "backend": jax.default_backend(),
            "device": getattr(dev, "device_kind", str(dev))}
