"""Per-program XLA compile options (`jit_with`; the walks' own are `sim.rollout.WALK_XLA_OPTIONS`),
and those of the programs whose run time outweighs their compilation: training loops (the CNN's
epochs) and the soil fits' Jacobians and gradients, each run hundreds of times (`jit_full_opt`).

The run-bound ones are compiled at XLA's default backend optimisation level (LLVM -O3 for the CPU code) even
where the process asks for less with `XLA_FLAGS=--xla_backend_optimization_level=N`, as the test
suite does to compile its hundreds of small programs faster: at level 0 a 1-D convolution runs
~40× slower on CPU (measured), which would make the CNN's training the slowest part of any run
that lowered the level. With XLA_FLAGS unset this is the level every program gets, so results and
speed for users are unchanged.

JAX accepts compiler options on the outermost jit only (a nested one raises ValueError), so a
public function stays a plain jit that composes (jit, vmap, grad) and the library's own top-level
call goes through `jit_full_opt(public_fn)`.
"""
from __future__ import annotations

import jax

#: XLA's default backend optimisation level, pinned for run-bound programs
FULL_OPT = {"xla_backend_optimization_level": 3}


def jit_with(options: dict, fn=None, **kw):
    """jax.jit of `fn` compiled with the XLA `options` (a dict of XLA debug options; the same other
    arguments as jax.jit; with fn None, a decorator). The outermost jit only (see above)."""
    if fn is None:
        return lambda f: jax.jit(f, compiler_options=options, **kw)
    return jax.jit(fn, compiler_options=options, **kw)


def jit_full_opt(fn=None, **kw):
    """jit_with(FULL_OPT, ...): for a run-bound program."""
    return jit_with(FULL_OPT, fn, **kw)
