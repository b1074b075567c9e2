"""Foot penalty contact model (thesis Eq 4.15–4.20): a spherical foot on a Bekker–Wong soil.

Normal force: Bekker pressure integrated over the spherical cap at sinkage z, each ring at its
local sinkage δ(r) = z − (R − √(R² − r²)); with u = R − √(R² − r²), r dr = (R − u) du, so

    F_n = 2π k ∫_0^min(z,R) (z − u)^n (R − u) du  (= 2π k [R z^(n+1)/(n+1) − z^(n+2)/((n+1)(n+2))] for z ≤ R),

k = k_c/b + k_phi, b = 2a the contact diameter, a = √(2Rz − z²); plus a damping term −d ż while
penetrating (no tension). Tangential force: Janosi–Hanamoto on the contact patch,
F_t = (c A + F_n tan φ)(1 − e^{−|j|/K}) against the slip j accumulated while in contact.
Units: m, s, N, Pa.
"""
from __future__ import annotations

import chex
import jax.numpy as jnp

from iartec_jax.soil.bekker import BekkerSoil, safe_pow


@chex.dataclass(frozen=True)
class PenaltyState:
    """slip: tangential slip accumulated in contact (2,) [m]; pos: foot centre-bottom (3,) [m]."""

    slip: chex.Array
    pos: chex.Array


def sphere_normal_force(z, R, soil: BekkerSoil):
    """Bekker normal force [N] on a spherical foot of radius R [m] at sinkage z [m] (Eq 4.15–4.16).

    The foot is its lower surface extruded upward (a sphere on a shaft of the same radius), so past
    z = R every ring keeps sinking: with w = z − u and w_lo = max(z − R, 0),
    F = 2π k [(R − z)(z^(n+1) − w_lo^(n+1))/(n+1) + (z^(n+2) − w_lo^(n+2))/(n+2)],
    which is the cap formula for z ≤ R.
    """
    z = jnp.maximum(z, 0.0)
    zc = jnp.minimum(z, R)
    q = 2 * R * zc - zc * zc
    a = jnp.where(q > 1e-14, jnp.sqrt(jnp.where(q > 1e-14, q, 1.0)), 0.0)   # finite gradient at z = 0
    b = jnp.maximum(2 * a, 1e-6)
    k = soil.k_c / b + soil.k_phi
    n = soil.n
    w_lo = jnp.maximum(z - R, 0.0)
    return 2 * jnp.pi * k * ((R - z) * (safe_pow(z, n + 1) - safe_pow(w_lo, n + 1)) / (n + 1)
                             + (safe_pow(z, n + 2) - safe_pow(w_lo, n + 2)) / (n + 2))


def penalty_step(soil: BekkerSoil, state: PenaltyState, pos, dt, *, R: float, damping: float = 0.0):
    """One contact step of a spherical foot whose lowest point moves to `pos` (3,) [m] over dt [s].

    Returns (new PenaltyState, force (3,) [N] of the soil on the foot).
    """
    pos = jnp.asarray(pos)
    vel = (pos - state.pos) / dt
    z = jnp.maximum(-pos[2], 0.0)
    in_contact = z > 0
    fn = sphere_normal_force(z, R, soil) + damping * jnp.maximum(-vel[2], 0.0) * in_contact   # Eq 4.17
    slip = jnp.where(in_contact, state.slip + (pos[:2] - state.pos[:2]), 0.0)
    jm = jnp.sqrt(jnp.sum(slip**2) + 1e-16)
    area = jnp.pi * jnp.maximum(2 * R * jnp.minimum(z, R) - jnp.minimum(z, R) ** 2, 0.0)
    ft = (soil.c * area + fn * jnp.tan(soil.phi)) * (1 - jnp.exp(-jm / soil.K))            # Eq 4.18–4.20
    f_xy = -ft * slip / jm
    return PenaltyState(slip=slip, pos=pos), jnp.concatenate([f_xy, fn[None]])
