"""Checks at public boundaries (STYLE 15): clear errors naming the argument.

These run on concrete (non-traced) values only; under ``jit`` they check shapes
and dtypes but skip value checks, and kernels rely on masks and safe values.
"""

from __future__ import annotations

from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mrjax._errors import InputError


def is_concrete(x) -> bool:
    """True when ``x`` holds values (not a tracer under jit/vmap/grad)."""
    return not isinstance(x, jax.core.Tracer)


def as_float_array(x, name: str):
    """Convert to a floating JAX array (keeps float64 when x64 is enabled)."""
    try:
        a = jnp.asarray(x)
    except Exception as e:  # noqa: BLE001
        raise InputError(f"{name}: expected an array of numbers, got {type(x).__name__} ({e})") from None
    if not jnp.issubdtype(a.dtype, jnp.floating):
        if jnp.issubdtype(a.dtype, jnp.integer) or a.dtype == jnp.bool_:
            a = a.astype(jnp.result_type(float))
        else:
            raise InputError(f"{name}: expected a floating-point array, got dtype {a.dtype}")
    return a


def check_finite(a, name: str) -> None:
    """Raise if a concrete array holds NaN or inf.

    An array on an accelerator is checked there (one reduction, one bool back):
    copying it to the host first cost more than the kernels it guards (262,144
    wrench sets, 302 MB in float32, on a GPU). Host and CPU arrays are checked
    by NumPy (no copy; faster than an XLA reduction on a CPU).
    """
    if not is_concrete(a):
        return
    if isinstance(a, jax.Array) and any(d.platform != "cpu" for d in a.devices()):
        if not (jnp.issubdtype(a.dtype, jnp.floating) or jnp.issubdtype(a.dtype, jnp.complexfloating)):
            return
        if bool(jnp.all(jnp.isfinite(a))):
            return
    arr = np.asarray(a)
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise InputError(f"{name}: expected finite values, found {bad} NaN/inf entries")


def check_shape(a, name: str, trailing: Sequence[int | None], *, min_batch: int = 0) -> None:
    """Check the trailing dimensions of ``a`` (``None`` matches any size)."""
    shape = tuple(a.shape)
    n = len(trailing)
    if len(shape) < n + min_batch:
        raise InputError(f"{name}: expected shape (..., {', '.join('*' if t is None else str(t) for t in trailing)}), got {shape}")
    tail = shape[len(shape) - n :]
    for got, want in zip(tail, trailing):
        if want is not None and got != want:
            raise InputError(
                f"{name}: expected shape (..., {', '.join('*' if t is None else str(t) for t in trailing)}), got {shape}"
            )
