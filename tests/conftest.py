"""Test conventions: jit / no-jit variants, gradient checks, hypothesis profiles, opt-in float64."""
from __future__ import annotations

import contextlib
import os

import jax
import pytest
from hypothesis import HealthCheck, settings

os.environ.setdefault("JAX_PLATFORMS", "cpu")

settings.register_profile("ci", max_examples=15, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=50, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(params=["jit", "nojit"])
def maybe_jit(request):
    """Run a function jitted and not (like optax's / mjx's variants)."""
    if request.param == "jit":
        return jax.jit
    return lambda f, **kw: f


@contextlib.contextmanager
def enable_x64():
    """float64 only inside the block, for tests that need it (finite differences)."""
    prev = jax.config.jax_enable_x64
    jax.config.update("jax_enable_x64", True)
    try:
        yield
    finally:
        jax.config.update("jax_enable_x64", prev)


@pytest.fixture
def x64():
    with enable_x64():
        yield
