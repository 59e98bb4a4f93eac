"""Opt-in persistent compilation cache: importing mrjax leaves JAX's config alone; the helper and the CLI's
environment switch set it; a second process reuses the first one's executables (JAX's cache-hit event)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from mrjax import InputError, enable_compilation_cache

_CHILD = r"""
import json, sys
import jax, jax.numpy as jnp
from jax._src import monitoring
hits = []
monitoring.register_event_listener(lambda name, **kw: hits.append(name) if name.endswith("cache_hits") else None)
import mrjax
before = jax.config.jax_compilation_cache_dir
mode = sys.argv[1]
if mode == "helper":
    path = mrjax.enable_compilation_cache(sys.argv[2], min_compile_time_s=0)
else:
    from mrjax._cache import cache_from_env
    path = cache_from_env(disabled=(mode == "disabled"))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
f = jax.jit(lambda x: jnp.cumsum(jnp.sin(x) * 3.0) @ x)
float(f(jnp.arange(37.0)))
print(json.dumps({"before": before, "path": path, "hits": len(hits)}))
"""


def _child(mode, tmp, env_value=None):
    env = dict(os.environ)
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env.pop("MRJAX_COMPILE_CACHE", None)
    if env_value is not None:
        env["MRJAX_COMPILE_CACHE"] = env_value
    r = subprocess.run([sys.executable, "-c", _CHILD, mode, str(tmp)], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_helper_writes_and_the_next_process_hits(tmp_path):
    d = tmp_path / "xla"
    first = _child("helper", d)
    assert first["before"] is None  # importing mrjax did not configure a cache
    assert first["path"] == str(d) and first["hits"] == 0
    assert any(d.iterdir())
    second = _child("helper", d)
    assert second["hits"] >= 1


def test_cli_environment_switch(tmp_path):
    d = tmp_path / "env_cache"
    on = _child("env", tmp_path, env_value=str(d))
    assert on["path"] == str(d) and any(d.iterdir())
    assert _child("env", tmp_path, env_value="0")["path"] is None
    assert _child("disabled", tmp_path, env_value=str(d))["path"] is None


@pytest.fixture
def no_session_cache():
    """The test session's own cache (tests/conftest.py) unset, so that the helper checks its arguments."""
    import jax

    saved = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", None)
    yield
    jax.config.update("jax_compilation_cache_dir", saved)


def test_bad_arguments(tmp_path, no_session_cache):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError, match="path"):
        enable_compilation_cache(str(f))
    with pytest.raises(InputError, match="min_compile_time_s"):
        enable_compilation_cache(str(tmp_path), min_compile_time_s=-1)
