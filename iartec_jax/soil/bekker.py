"""Classical terramechanics: Bekker pressure–sinkage, Reece, Janosi–Hanamoto shear, rigid wheel.

All functions are pure JAX, jit/vmap/grad-able, SI units throughout:
sinkage z [m], pressure and stress [Pa], k_c [N/m^(n+1)], k_phi [N/m^(n+2)], c [Pa], phi [rad],
K (shear deformation modulus) [m], forces [N], torques [N·m], angles [rad].

Equation numbers refer to the iARTEC thesis (chapter 4).
"""
from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np

_TINY = 1e-12


@chex.dataclass(frozen=True)
class BekkerSoil:
    """Bekker–Wong soil parameters (scalars or arrays of one common shape), SI units.

    Attributes:
      k_c: cohesive modulus of deformation [N/m^(n+1)].
      k_phi: frictional modulus of deformation [N/m^(n+2)].
      n: sinkage exponent [-].
      c: cohesion [Pa].
      phi: internal friction angle [rad].
      K: Janosi–Hanamoto shear deformation modulus [m].
      gamma: unit weight of the soil [N/m^3] (bulldozing, Reece form).
      k_e: elastic unloading stiffness [Pa/m] (pressure lost per metre of rebound).
    """

    k_c: chex.Array
    k_phi: chex.Array
    n: chex.Array
    c: chex.Array
    phi: chex.Array
    K: chex.Array
    gamma: chex.Array
    k_e: chex.Array


def safe_pow(z, n):
    """z**n for z >= 0 with finite gradients at z = 0 (value 0 there)."""
    zp = jnp.maximum(z, 0.0)
    safe = jnp.where(zp > _TINY, zp, 1.0)
    return jnp.where(zp > _TINY, safe**n, 0.0)


def bekker_pressure(z, b, k_c, k_phi, n):
    """Bekker pressure–sinkage p = (k_c/b + k_phi) z^n (Eq 4.1, 4.13–4.14).

    Args:
      z: sinkage [m], any shape; negative values give zero pressure.
      b: smaller dimension of the contact patch (plate width or radius convention of the caller) [m].
      k_c, k_phi, n: Bekker parameters (broadcast with z).
    Returns:
      pressure [Pa], broadcast shape.
    """
    return (k_c / b + k_phi) * safe_pow(z, n)


def reece_pressure(z, b, c, gamma, k_c_prime, k_phi_prime, n):
    """Reece's dimensionless pressure–sinkage form p = (c k_c' + gamma b k_phi') (z/b)^n (Eq 4.12).

    Args:
      z: sinkage [m]; b: plate width [m]; c: cohesion [Pa]; gamma: unit weight [N/m^3];
      k_c_prime, k_phi_prime: dimensionless Reece moduli; n: exponent.
    Returns: pressure [Pa].
    """
    return (c * k_c_prime + gamma * b * k_phi_prime) * safe_pow(z / b, n)


def shear_strength(sigma, c, phi):
    """Mohr–Coulomb shear strength tau_max = c + sigma tan(phi) [Pa] (Eq 4.7)."""
    return c + jnp.maximum(sigma, 0.0) * jnp.tan(phi)


def janosi_shear(j, sigma, c, phi, K):
    """Janosi–Hanamoto shear stress tau = (c + sigma tan phi)(1 - exp(-|j|/K)) (Eq 4.17–4.18).

    Args:
      j: shear displacement [m] (sign ignored; the caller sets the direction).
      sigma: normal stress [Pa]; c [Pa]; phi [rad]; K [m].
    Returns: shear stress magnitude [Pa].
    """
    return shear_strength(sigma, c, phi) * (1.0 - jnp.exp(-jnp.abs(j) / K))


def plate_sinkage(load, area, b, k_c, k_phi, n):
    """Static sinkage of a flat plate of given area under a normal load (inverse of Eq 4.14) [m]."""
    p = jnp.maximum(load, 0.0) / area
    return safe_pow(p / (k_c / b + k_phi), 1.0 / n)


# ----------------------------------------------------------------------------------------------
# Rigid wheel (Wong–Reece stress distribution, Eq 4.2–4.11)
# ----------------------------------------------------------------------------------------------
_GL_X, _GL_W = np.polynomial.legendre.leggauss(48)


def _gauss(f, a, b):
    """Fixed 48-point Gauss–Legendre integral of f over [a, b] (vectorised in f)."""
    x = 0.5 * (b - a) * jnp.asarray(_GL_X) + 0.5 * (b + a)
    return 0.5 * (b - a) * jnp.sum(jnp.asarray(_GL_W) * f(x))


def _entry_angle(z, r):
    """theta_1 = arccos(1 - z/r) written as 2 arcsin(sqrt(z / 2r)), with a finite gradient at z = 0."""
    q = jnp.clip(z / (2.0 * r), 0.0, 1.0)
    safe = jnp.where(q > _TINY, q, 1.0)
    return jnp.where(q > _TINY, 2.0 * jnp.arcsin(jnp.sqrt(safe)), 0.0)


def wheel_angles(z, r, slip, c1=0.43, c2=0.32, c3=0.0):
    """Entry, maximum-stress and exit angles of a rigid wheel (Eq 4.2–4.3) [rad].

    theta_1 = arccos(1 - z/r), theta_m = (c1 + c2 s) theta_1, theta_2 = -c3 theta_1.
    """
    theta1 = _entry_angle(z, r)
    theta_m = (c1 + c2 * slip) * theta1
    theta2 = -c3 * theta1
    return theta1, theta_m, theta2


def wheel_normal_stress(theta, z, r, b, soil: BekkerSoil, slip, c1=0.43, c2=0.32, c3=0.0):
    """Normal stress sigma(theta) under a rigid wheel (Eq 4.4–4.5) [Pa].

    Front region (theta_m..theta_1): sigma = k r^n (cos theta - cos theta_1)^n;
    rear region (theta_2..theta_m): the front law at the equivalent angle
    theta_1 - (theta - theta_2)/(theta_m - theta_2) (theta_1 - theta_m).
    """
    theta1, theta_m, theta2 = wheel_angles(z, r, slip, c1, c2, c3)
    k = soil.k_c / b + soil.k_phi
    front = k * r**soil.n * safe_pow(jnp.cos(theta) - jnp.cos(theta1), soil.n)
    theta_eq = theta1 - (theta - theta2) / jnp.maximum(theta_m - theta2, _TINY) * (theta1 - theta_m)
    rear = k * r**soil.n * safe_pow(jnp.cos(theta_eq) - jnp.cos(theta1), soil.n)
    return jnp.where(theta >= theta_m, front, rear)


def wheel_shear_displacement(theta, z, r, slip):
    """Shear displacement j(theta) = r[(theta_1 - theta) - (1 - s)(sin theta_1 - sin theta)] (Eq 4.6) [m]."""
    theta1 = _entry_angle(z, r)
    return r * ((theta1 - theta) - (1.0 - slip) * (jnp.sin(theta1) - jnp.sin(theta)))


def wheel_forces(z, r, b, soil: BekkerSoil, slip, c1=0.43, c2=0.32, c3=0.0):
    """Rigid-wheel integrals (Eq 4.8–4.11): vertical load, drawbar pull and driving torque.

    F_z = r b ∫ (sigma cos θ + tau sin θ) dθ,  DP = r b ∫ (tau cos θ - sigma sin θ) dθ,
    T = r^2 b ∫ tau dθ, over θ in [theta_2, theta_1].

    Args:
      z: sinkage [m]; r: wheel radius [m]; b: wheel width [m]; soil: BekkerSoil; slip: s in [-1, 1].
    Returns:
      (F_z [N], DP [N], T [N·m]).
    """
    theta1, theta_m, theta2 = wheel_angles(z, r, slip, c1, c2, c3)

    def stresses(th):
        sig = wheel_normal_stress(th, z, r, b, soil, slip, c1, c2, c3)
        j = wheel_shear_displacement(th, z, r, slip)
        tau = janosi_shear(j, sig, soil.c, soil.phi, soil.K) * jnp.sign(j)
        return sig, tau

    def integrand(th, which):
        sig, tau = stresses(th)
        if which == "fz":
            return sig * jnp.cos(th) + tau * jnp.sin(th)
        if which == "dp":
            return tau * jnp.cos(th) - sig * jnp.sin(th)
        return tau

    out = []
    for which in ("fz", "dp", "t"):
        f = lambda th, w=which: integrand(th, w)  # noqa: E731
        out.append(_gauss(f, theta2, theta_m) + _gauss(f, theta_m, theta1))
    fz, dp, t = out
    return r * b * fz, r * b * dp, r * r * b * t


def wheel_sinkage(load, r, b, soil: BekkerSoil, slip, iters: int = 60):
    """Sinkage z [m] at which the wheel's vertical force equals `load` [N] (bisection, jittable)."""

    def body(_, lohi):
        lo, hi = lohi
        mid = 0.5 * (lo + hi)
        fz, _, _ = wheel_forces(mid, r, b, soil, slip)
        return jnp.where(fz > load, lo, mid), jnp.where(fz > load, mid, hi)

    lo, hi = jax.lax.fori_loop(0, iters, body, (jnp.asarray(0.0), jnp.asarray(r)))
    return 0.5 * (lo + hi)
