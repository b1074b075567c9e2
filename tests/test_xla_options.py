"""jit_full_opt: jax.jit with XLA's default optimisation level pinned; the values and derivatives
of jax.jit, as a call and as a decorator with static arguments (to float rounding: under the
suite's level-0 flags jax.jit's sum of 17 floats differs from the level-3 one in its last bit)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from iartec_jax.xla_options import FULL_OPT, jit_full_opt


def _f(n, x):
    return jnp.sum(jnp.sin(x) ** n)


def test_same_values_and_gradients_as_jax_jit():
    x = jnp.linspace(-1.0, 2.0, 17)
    a = jit_full_opt(_f, static_argnums=0)
    b = jit_full_opt(static_argnums=0)(_f)
    ref = jax.jit(_f, static_argnums=0)
    for n in (1, 3):
        np.testing.assert_allclose(np.asarray(a(n, x)), np.asarray(ref(n, x)), rtol=1e-6)
        np.testing.assert_array_equal(np.asarray(b(n, x)), np.asarray(a(n, x)))
    g = jit_full_opt(jax.grad(lambda x: ref(3, x)))(x)           # the outermost jit around a plain one
    np.testing.assert_allclose(np.asarray(g), np.asarray(3 * jnp.sin(x) ** 2 * jnp.cos(x)), rtol=1e-5, atol=1e-7)
    with pytest.raises(ValueError, match="top-level"):           # why public functions stay plain jits
        jax.grad(lambda x: a(3, x))(x)
    assert FULL_OPT == {"xla_backend_optimization_level": 3}
