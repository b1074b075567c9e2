"""Solvers of the SVM dual, a box-constrained quadratic programme (thesis Eq 5.4 in the dual):

    min_α  ½ αᵀ Q α − Σ α_i    subject to 0 ≤ α_i ≤ C_i,      Q = diag(y) K diag(y)

(the bias is folded into K as a constant, so there is no equality constraint). C_i = 0 removes a
sample (used to pad one-vs-one problems to one size). Two solvers, both pure JAX and batched over
machines by `vmap` or by matrix products:

- `coordinate_descent`: exact one-variable updates in a random order per epoch (liblinear's dual
  method); few epochs, but each update is sequential.
- `projected_gradient`: accelerated projected gradient (FISTA) with adaptive restart; every
  iteration is one product with Q for all machines at once (BLAS-friendly).
- `working_set`: greedy coordinate descent with second-order working-set selection (libsvm's
  WSS 2 in its one-variable form, which is exact here because there is no equality constraint):
  the gradient G = Qα − 1 is kept for all samples, and each step updates the one variable whose
  exact clipped Newton step lowers the objective most. One row of Q per step, no sweeps over
  samples that are already optimal: the fast choice for kernel machines, whose optimum is
  reached in a few steps per support vector.

Coordinate descent and the working-set method stop when the largest violation of the optimality conditions (projected
gradient) is below `tol`; projected gradient when the relative duality gap is below `tol`; all
after their iteration budget at the latest. They return the iterate and that measure.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def coordinate_descent(grad_i, update, state0, diag, C, n_epochs: int, tol: float, key, n_active: int | None = None,
                       q_alpha=None):
    """One machine by dual coordinate descent with shrinking (liblinear's dual method).

    grad_i(i, state) = (Qα)_i, update(i, δ, state) applies α_i += δ to the state that represents
    Qα (w for a linear machine); diag (n,) = Q_ii; C (n,). Each epoch visits the samples with
    C_i > 0 that are not shrunk, in a random order; n_active (static, ≥ their count) bounds the
    visits per epoch (the masked samples of a one-vs-one machine are skipped, not visited). A
    sample at a bound whose gradient points out of the box by more than the last epoch's largest
    violation is shrunk (left out) until the shrunk problem converges; then all are visited again
    to confirm. Stops when the largest violation over all samples is below tol or, given
    q_alpha(state) = Qα (n,), when the relative duality gap is. Returns (α (n,), violation)."""
    n = diag.shape[0]
    steps = n if n_active is None else min(int(n_active), n)
    inf = jnp.asarray(jnp.inf, diag.dtype)

    def epoch(carry):
        alpha, state, k, _, ep, shrunk, hi, lo = carry
        k, sub = jax.random.split(k)
        skip = (C <= 0) | shrunk
        order = jnp.argsort(jax.random.uniform(sub, (n,)) + 2.0 * skip)          # visited samples first
        count = jnp.minimum(jnp.sum(~skip), steps)

        def step(j, c):
            alpha, state, shrunk, pmax, pmin = c
            i = order[j]
            g = grad_i(i, state) - 1.0
            a = alpha[i]
            out = ((a <= 0) & (g > hi)) | ((a >= C[i]) & (g < lo))               # shrink this one
            pg = jnp.where(a <= 0, jnp.minimum(g, 0.0), jnp.where(a >= C[i], jnp.maximum(g, 0.0), g))
            pg = jnp.where(out, 0.0, pg)
            new = jnp.clip(a - g / jnp.maximum(diag[i], 1e-12), 0.0, C[i])
            delta = jnp.where(out, 0.0, new - a)
            state = jax.lax.cond(delta != 0, lambda st: update(i, delta, st), lambda st: st, state)
            return (alpha.at[i].add(delta), state, shrunk.at[i].set(out),
                    jnp.maximum(pmax, pg), jnp.minimum(pmin, pg))

        alpha, state, shrunk, pmax, pmin = jax.lax.fori_loop(0, count, step, (alpha, state, shrunk, -inf, inf))
        viol = jnp.maximum(pmax, -pmin)
        done_shrunk = viol <= tol
        any_shrunk = jnp.any(shrunk)
        # converged on the shrunk problem: un-shrink everything and check with a full epoch
        shrunk = jnp.where(done_shrunk, jnp.zeros_like(shrunk), shrunk)
        viol = jnp.where(done_shrunk & any_shrunk, inf, viol)
        hi = jnp.where(done_shrunk, inf, jnp.where(pmax > 0, pmax, inf))
        lo = jnp.where(done_shrunk, -inf, jnp.where(pmin < 0, pmin, -inf))
        if q_alpha is not None:
            viol = jnp.where(duality_gap(alpha, q_alpha(state), C) <= tol, 0.0, viol)
        return alpha, state, k, viol, ep + 1, shrunk, hi, lo

    def cond(carry):
        return (carry[4] < n_epochs) & (carry[3] > tol)

    init = (jnp.zeros(n, diag.dtype), state0, key, inf, 0, jnp.zeros(n, bool), inf, -inf)
    alpha, _, _, viol, *_ = jax.lax.while_loop(cond, epoch, init)
    return alpha, viol


def duality_gap(alpha, Qa, C):
    """Relative duality gap (…,) (P − D) / max(|P|, 1) of α with Qα = Qa: the primal objective
    P = ½αᵀQα + Σ C_i max(0, 1 − (Qα)_i) (the margins y_i f(x_i) are (Qα)_i) minus the dual
    D = Σα_i − ½αᵀQα. Zero at the optimum; an upper bound on both objectives' suboptimality."""
    quad = jnp.sum(alpha * Qa, -1)
    P = 0.5 * quad + jnp.sum(C * jnp.maximum(0.0, 1.0 - Qa), -1)
    D = jnp.sum(alpha, -1) - 0.5 * quad
    return (P - D) / jnp.maximum(jnp.abs(P), 1.0)


def lipschitz(matvec, shape, dtype, n_iter: int = 30, key=None):
    """Upper estimate (M,) of the largest eigenvalue of each machine's Q by power iteration;
    matvec(V (M, n)) = (Q_m v_m)_m."""
    key = jax.random.PRNGKey(0) if key is None else key
    v = jax.random.uniform(key, shape, dtype, 0.5, 1.5)

    def body(_, v):
        u = matvec(v)
        return u / jnp.maximum(jnp.linalg.norm(u, axis=-1, keepdims=True), 1e-30)

    v = jax.lax.fori_loop(0, n_iter, body, v / jnp.linalg.norm(v, axis=-1, keepdims=True))
    return 1.05 * jnp.sum(v * matvec(v), -1) + 1e-12


def projected_gradient(matvec, C, n_iter: int, tol: float, check_every: int = 10):
    """All machines at once by FISTA with gradient-based adaptive restart.

    matvec(A (M, n)) = (Q_m α_m)_m for every machine m; C (M, n) bounds (0 masks a sample).
    Stops when every machine's relative duality gap is below tol (checked every `check_every`
    iterations) or after n_iter. Returns (α (M, n), relative duality gap (M,)). Each iteration costs one
    `matvec`; Qα is carried along
    (Q y is a linear combination of the last two products), so no extra product is needed."""
    M, n = C.shape
    L = lipschitz(matvec, (M, n), C.dtype)[:, None]
    a0 = jnp.zeros_like(C)

    def cond(c):
        return (c[6] < n_iter) & (jnp.max(c[5]) > tol)

    def step(_, c):
        a, Qa, a_prev, Qa_prev, t = c
        beta = ((t - 1.0) / (t + 2.0))[:, None]                  # momentum, restarted per machine
        yv = a + beta * (a - a_prev)
        gy = Qa + beta * (Qa - Qa_prev) - 1.0                      # ∇f(y) = Qy − 1, Qy by linearity
        a_new = jnp.clip(yv - gy / L, 0.0, C)
        restart = jnp.sum(gy * (a_new - a), -1) > 0               # O'Donoghue–Candès gradient test
        return a_new, matvec(a_new), a, Qa, jnp.where(restart, 0.0, t + 1.0)

    def body(c):
        *state, _, it = c
        state = jax.lax.fori_loop(0, check_every, step, tuple(state))
        return (*state, duality_gap(state[0], state[1], C), it + check_every)

    init = (a0, jnp.zeros_like(C), a0, jnp.zeros_like(C), jnp.zeros((M,), C.dtype),
            jnp.full((M,), jnp.inf, C.dtype), 0)
    a, Qa, *_ = jax.lax.while_loop(cond, body, init)         # n_iter rounded up to check_every
    return a, duality_gap(a, Qa, C)



def working_set(row, diag, C, n_iter: int, tol: float, check_every: int = 32):
    """One machine by greedy coordinate descent with second-order working-set selection.

    row(i) = Q[i] (n,), one row of the (symmetric) Q; diag (n,) = Q_ii; C (n,) bounds (0 masks a
    sample). At each step every variable's exact one-variable step δ_i = clip(α_i − G_i/Q_ii, 0,
    C_i) − α_i and its decrease of the objective −(G_i δ_i + ½ Q_ii δ_i²) are computed from the
    kept gradient G = Qα − 1; the variable of largest decrease is updated and G += δ_i Q[i].
    Stops when the largest violation of the optimality conditions (projected gradient) is below
    tol (checked every `check_every` steps) or after n_iter steps. Returns (α (n,), violation,
    steps taken)."""
    d = jnp.maximum(diag, 1e-12)

    def step(_, c):
        a, G = c
        delta = jnp.clip(a - G / d, 0.0, C) - a
        i = jnp.argmax(-(G * delta + 0.5 * d * delta * delta))
        return a.at[i].add(delta[i]), G + delta[i] * row(i)

    def violation(a, G):
        pg = jnp.where(a <= 0, jnp.minimum(G, 0.0), jnp.where(a >= C, jnp.maximum(G, 0.0), G))
        return jnp.max(jnp.abs(jnp.where(C > 0, pg, 0.0)))

    def body(c):
        a, G, _, it = c
        a, G = jax.lax.fori_loop(0, check_every, step, (a, G))
        return a, G, violation(a, G), it + check_every

    init = (jnp.zeros_like(C), -jnp.ones_like(C), jnp.asarray(jnp.inf, C.dtype), 0)
    a, _, viol, it = jax.lax.while_loop(lambda c: (c[3] < n_iter) & (c[2] > tol), body, init)
    return a, viol, it
