"""Metric of terrain classes for navigation, MTCN (thesis §7.3–7.5, Eq 7.2–7.4): class map → Λ per
cell → cost per metre J = 1/(τ·Λ).

Λ ∈ [0, 1] is how well the robot does on a terrain class (1 = best); τ ∈ {0, 1} marks traversable
cells. τ = 0 or Λ = 0 is impassable (J = inf). Cells of unknown class are treated by a strategy:
- "explore": Λ = 1 (optimistic: unknown ground is worth trying),
- "avoid": Λ = 0 (unknown ground is an obstacle),
- "intermediate" (the thesis's rule): an unknown patch whose area is at most half the robot's
  footprint takes the mean Λ of the known cells around it (the robot can step over or across it);
  a larger patch gets Λ = 0.
Reproducing Fig 8.49/8.50: the thesis text gives Λ_tile = 1, Λ_grass = 0.25 yet reports the robot
choosing grass; with J = 1/(τΛ) that happens only with the values the other way round, which is
what `FIG_8_49` holds (the reported behaviour is reproduced, the text's values are not).
"""
from __future__ import annotations

import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np

UNKNOWN = -1
STRATEGIES = ("explore", "avoid", "intermediate")
FIG_8_49 = {"grass": 1.0, "tile": 0.25}


class MTCNError(ValueError):
    pass


def load(path) -> dict:
    """MTCN JSON: {"classes": {"<name>": Λ, ...}, "unknown": "explore|avoid|intermediate",
    "footprint": area [m²] (for "intermediate")} — or a plain {"<name>": Λ} mapping."""
    p = Path(path)
    try:
        d = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise MTCNError(f"{p}: cannot read MTCN JSON ({e})") from None
    if not isinstance(d, dict):
        raise MTCNError(f"{p}: expected a JSON object")
    classes = d.get("classes", d if "classes" not in d else None)
    if not isinstance(classes, dict) or not classes:
        raise MTCNError(f"{p}: field 'classes' must map class names to Λ in [0, 1]")
    out = {}
    for k, v in classes.items():
        if k in ("unknown", "footprint"):
            continue
        if not isinstance(v, (int, float)) or not 0.0 <= float(v) <= 1.0:
            raise MTCNError(f"{p}: classes.{k}: Λ must be a number in [0, 1], got {v!r}")
        out[str(k)] = float(v)
    strategy = d.get("unknown", "intermediate")
    if strategy not in STRATEGIES:
        raise MTCNError(f"{p}: field 'unknown' must be one of {', '.join(STRATEGIES)}, got {strategy!r}")
    fp = d.get("footprint", 0.25)
    if not isinstance(fp, (int, float)) or not fp > 0:
        raise MTCNError(f"{p}: field 'footprint' must be a positive area [m²], got {fp!r}")
    return dict(classes=out, unknown=strategy, footprint=float(fp))


def lambda_map(classes, metric, unknown: str = "intermediate", footprint: float = 0.25, h: float = 1.0):
    """Λ per cell (H, W) float32 from class indices (H, W) int (UNKNOWN or any index ≥ len(metric)
    = unknown) and metric (C,) Λ per class. footprint [m²], h [m] the cell size."""
    if unknown not in STRATEGIES:
        raise MTCNError(f"unknown-terrain strategy must be one of {', '.join(STRATEGIES)}, got {unknown!r}")
    cls = np.asarray(classes)
    metric = np.asarray(metric, np.float32)
    unk = (cls < 0) | (cls >= len(metric))
    lam = np.where(unk, 0.0, metric[np.clip(cls, 0, len(metric) - 1)]).astype(np.float32)
    if not unk.any() or unknown == "avoid":
        return lam
    if unknown == "explore":
        return np.where(unk, 1.0, lam).astype(np.float32)
    from scipy import ndimage

    lab, n = ndimage.label(unk, structure=np.ones((3, 3)))
    area = ndimage.sum(np.ones_like(lab), lab, np.arange(1, n + 1)) * h * h
    for k in np.nonzero(area <= footprint / 2)[0]:
        comp = lab == k + 1
        ring = ndimage.binary_dilation(comp, np.ones((3, 3))) & ~unk
        lam[comp] = float(lam[ring].mean()) if ring.any() else 0.0
    return lam


def cost(lam, tau=None):
    """J = 1/(τ·Λ) per cell [1/m]; inf where τ·Λ = 0. Differentiable in Λ where Λ > 0 (JAX)."""
    lam = jnp.asarray(lam, jnp.float32)
    t = jnp.ones_like(lam) if tau is None else jnp.asarray(tau, jnp.float32)
    tl = t * lam
    return jnp.where(tl > 0, 1.0 / jnp.where(tl > 0, tl, 1.0), jnp.inf)


def class_cost(classes, metric, tau=None, unknown: str = "intermediate", footprint: float = 0.25, h: float = 1.0):
    """Cost map J (H, W) from a class map: `lambda_map` then `cost`."""
    return cost(lambda_map(classes, metric, unknown, footprint, h), tau)


def metric_cost(metric, classes, tau=None):
    """J (H, W) as a differentiable function of the per-class metric (C,) (known classes only):
    for gradients of path cost with respect to each class's Λ."""
    cls = jnp.asarray(classes)
    lam = jnp.asarray(metric, jnp.float32)[jnp.clip(cls, 0, len(metric) - 1)]
    return cost(lam, tau)
