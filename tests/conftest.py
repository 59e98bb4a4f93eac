"""Test session config: x64 on, strict rank promotion (STYLE 11), and a persistent compilation cache.

The library itself never changes global JAX config; only the test session does.

The root conftest releases JAX's in-memory caches after every module (memory maps), so kernels that several
modules share would be compiled again by each. A persistent compilation cache in a fresh folder for this
session (shared by pytest-xdist's workers through the environment, removed at exit) gives those modules the
first one's executables. It is set in JAX's config, not through ``JAX_COMPILATION_CACHE_DIR``, so that
subprocesses started by tests (tests/test_cache.py, the notebooks) do not inherit it.
"""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=4")
os.environ.setdefault("MUJOCO_GL", "disable")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MRJAX_COMPILE_CACHE", "0")  # in-process CLI calls: no persistent cache (tested in a subprocess)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")

_CACHE_ENV = "MRJAX_TEST_XLA_CACHE"
if not os.environ.get(_CACHE_ENV):
    os.environ[_CACHE_ENV] = tempfile.mkdtemp(prefix="mrjax-test-xla-")
    atexit.register(shutil.rmtree, os.environ[_CACHE_ENV], True)  # the process that made it (xdist: the controller)
jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE_ENV])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
