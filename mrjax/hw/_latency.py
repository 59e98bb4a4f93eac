"""Low-latency execution of a jitted controller on a CPU (batch 1, at a fixed rate).

Two settings shorten one controller call on a CPU, both measured in
``python -m benchmarks control``:

- **Synchronous dispatch.** By default JAX hands every CPU computation to a
  dispatch thread and the caller waits for it: two thread switches per call,
  and on a pinned core the waiting thread and the worker share that core. With
  synchronous dispatch the computation runs on the calling thread. JAX reads this
  setting once, when it creates its CPU backend, so it must be chosen before the
  first JAX computation of the process (:func:`use_synchronous_cpu_dispatch`; it is
  an absl flag, ``--jax_cpu_enable_async_dispatch=false``, not read from the
  environment). The library never sets it on import.
- **Single-threaded small matrix products** (:data:`LOW_LATENCY_CPU_OPTIONS`,
  passed per executable, so nothing global changes): the controller's products
  are 6 x 13 at most, too small to gain from XLA's Eigen thread pool.
"""

from __future__ import annotations

from typing import Any, Callable

#: XLA compiler options for a batch-1 controller executable on a CPU.
LOW_LATENCY_CPU_OPTIONS: dict[str, Any] = {"xla_cpu_multi_thread_eigen": False}


def _async_dispatch() -> bool:
    import jax

    return bool(jax.config.values.get("jax_cpu_enable_async_dispatch", True))


def use_synchronous_cpu_dispatch() -> None:
    """Make JAX run CPU computations on the calling thread (no dispatch thread).

    Call it at the start of a real-time process, before any JAX computation: JAX
    reads the setting when it creates its CPU backend.

    Raises:
        RuntimeError: JAX's backends already exist with asynchronous dispatch (the
            setting could no longer take effect).
    """
    import jax
    from jax._src import xla_bridge  # no public query for "backends created"

    if not _async_dispatch():
        return
    if xla_bridge.backends_are_initialized():
        raise RuntimeError(
            "use_synchronous_cpu_dispatch: JAX's CPU backend was already created with asynchronous dispatch; "
            "call this before the first JAX computation of the process"
        )
    jax.config.update("jax_cpu_enable_async_dispatch", False)


def cpu_dispatch_is_synchronous() -> bool:
    """True when JAX is set to run CPU computations on the calling thread."""
    return not _async_dispatch()


def low_latency_jit(fn: Callable, **jit_kwargs) -> Callable:
    """``jax.jit(fn)`` with :data:`LOW_LATENCY_CPU_OPTIONS` when the default backend is the CPU.

    On an accelerator this is plain ``jax.jit``. Keyword arguments go to ``jax.jit``.
    """
    import jax

    if jax.default_backend() == "cpu":
        opts = dict(LOW_LATENCY_CPU_OPTIONS)
        opts.update(jit_kwargs.pop("compiler_options", None) or {})
        jit_kwargs["compiler_options"] = opts
    return jax.jit(fn, **jit_kwargs)


def compile_low_latency(fn: Callable, *args, **kwargs):
    """Ahead-of-time compile ``fn`` (jitted or not) for these arguments; CPU options as :func:`low_latency_jit`.

    The returned executable accepts only arguments of the same shapes, dtypes and
    tree structure (it raises ``TypeError`` otherwise; it can never recompile).
    """
    import jax

    jitted = fn if hasattr(fn, "lower") else jax.jit(fn)
    lowered = jitted.lower(*args, **kwargs)
    if jax.default_backend() == "cpu":
        return lowered.compile(compiler_options=dict(LOW_LATENCY_CPU_OPTIONS))
    return lowered.compile()
