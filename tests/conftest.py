"""Test session config: x64 on, strict rank promotion (STYLE 11).

The library itself never changes global JAX config; only the test session does.
"""

import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=4")
os.environ.setdefault("MUJOCO_GL", "disable")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MRJAX_COMPILE_CACHE", "0")  # in-process CLI calls: no persistent cache (tested in a subprocess)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
