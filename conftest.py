"""Root pytest configuration (applies to tests/ and to the doctests under mrjax/).

XLA keeps every compiled executable of a process alive in JAX's caches, and on a
CPU each one holds its own memory mappings. The whole suite compiles thousands of
kernel shapes; in one process that exceeds Linux's default vm.max_map_count
(65,530) near the end and the next compilation crashes (a segfault inside XLA).
Releasing the caches after every test module keeps the process bounded; kernels
shared by several modules are compiled again, which costs a little time.
"""

import gc

import pytest


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_kernels():
    yield
    import jax

    jax.clear_caches()
    gc.collect()
