"""Λ per terrain class for the planner (thesis §7.5, MTCN), given or learned, and the cost map.

Learned Λ (thesis §9.2, future work there: the robot learns which terrain suits it from its own
data): each class's embodied cost is the geometric mean, over the chosen metrics (default the
vibration of the feet in the cell alone: the energy per metre of a cell is dominated by what the
robot was doing there — turning toward a new path costs more per metre than walking straight —
so it ranked grass below tile in the learned scenario; it stays available), of its median per-cell value divided by the best
class's; Λ =
1 / cost, so the best experienced class has Λ = 1 and a class twice as costly Λ = 0.5. A class
counts as experienced with at least `min_cells` associated cells. Optimism for what has not been
felt yet: while a class the camera sees confidently (`present_classes`) is unexperienced, it is assumed `1/optimism` (4) times
better than the best experienced one (Λ = 1 for it, experienced classes scaled by `optimism`), so
the robot goes to feel it — the exploring first run; once every class on the map is experienced,
Λ is the embodied ranking alone; a class not felt and not confidently seen is valued as the best
felt one. The mission loop explores so only in a world's first iARTEC
run (`EXPLORE_RUNS`): later runs use what was learned. Unseen cells under the "explore" strategy
take the Λ of the best felt class (`explore_lambda`), not 1: unseen ground is assumed as good as
the best ground felt, so exploration goes to classes seen but not felt, not anywhere unseen.
"""
from __future__ import annotations

import numpy as np

from iartec_jax.plan import mtcn as M

LEARN_METRICS = ("foot_vibration",)
OPTIMISM = 0.25
MIN_CELLS = 3
PRESENT_P = 0.8
EXPLORE_RUNS = 1


def embodied_costs(experience, metrics=LEARN_METRICS, min_cells: int = MIN_CELLS) -> dict:
    """{class: dict(n, cost (≥ 1, 1 = best), median per metric)} of the classes with ≥ min_cells cells.
    experience: [(class, {metric: value})] (store.Store.experience)."""
    by = {}
    for c, m in experience:
        vals = [m.get(k) for k in metrics]
        if all(v is not None and np.isfinite(v) and v > 0 for v in vals):
            by.setdefault(c, []).append(vals)
    med = {c: np.median(np.asarray(v), 0) for c, v in by.items() if len(v) >= min_cells}
    if not med:
        return {}
    best = np.min(np.stack(list(med.values())), 0)
    return {c: dict(n=len(by[c]), cost=float(np.exp(np.mean(np.log(v / best)))),
                    **{k: float(x) for k, x in zip(metrics, v)}) for c, v in med.items()}


def learned_mtcn(experience, classes, present=(), metrics=LEARN_METRICS, min_cells: int = MIN_CELLS,
                 optimism: float = OPTIMISM) -> tuple[dict, dict]:
    """(Λ per class name, embodied_costs) for `classes`; `present`: classes on the current map."""
    ec = embodied_costs(experience, metrics, min_cells)
    lam = {c: 1.0 / ec[c]["cost"] for c in ec}
    untried = [c for c in present if c not in ec]
    if not ec:
        return {c: 1.0 for c in classes}, ec
    scale = optimism if untried else 1.0
    best = max(lam.values())
    # unfelt: optimistic where confidently seen, else as good as the best felt ground
    return {c: scale * lam[c] if c in lam else (1.0 if c in untried else scale * best) for c in classes}, ec


def present_classes(dist, weight, classes, min_weight: float = 0.2, p_min: float = PRESENT_P,
                    min_cells: int = MIN_CELLS) -> list:
    """Classes the camera sees confidently: the fused class probability ≥ p_min on at least
    `min_cells` seen cells (a tile cell that looks 60 % sand-like does not make sand a terrain to
    go and feel)."""
    p = np.asarray(dist)
    ok = (np.asarray(weight) >= min_weight) & (p.max(-1) >= p_min)
    top = np.argmax(p, -1)[ok]
    return [c for k, c in enumerate(classes) if np.sum(top == k) >= min_cells]


def explore_lambda(lam: dict, ec: dict) -> float:
    """Λ of unseen cells under "explore" with learned Λ: that of the best felt class (1 if none)."""
    felt = [lam[c] for c in ec if c in lam]
    return max(felt) if felt else 1.0


def lambda_vector(mtcn: dict, classes) -> np.ndarray:
    """Λ (C,) in the order of `classes`; NaN for a class the MTCN does not give (treated as unknown)."""
    return np.asarray([mtcn.get(c, np.nan) for c in classes], np.float64)


def cell_lambda(dist, weight, lam, min_weight: float = 0.2, min_known: float = 0.3) -> np.ndarray:
    """Λ per cell (H, W), NaN for unknown cells, from the remote map's class distributions (H, W, C),
    summed confidences (H, W) and Λ per class (C,) (NaN: a class the MTCN does not value).

    Soft class assignment: Λ_cell = Σ_c p(c) Λ_c / Σ_c p(c) over the valued classes, when the cell
    was seen (weight ≥ min_weight) and the valued classes hold at least `min_known` of its
    probability; otherwise the cell is unknown. (A near-white tile seen from afar that the camera
    finds 60 % sand-like and 40 % tile-like is valued as tile when sand has no Λ.)"""
    lam = np.asarray(lam, np.float64)
    known = ~np.isnan(lam)
    p = np.asarray(dist, np.float64)
    mk = p[..., known].sum(-1)
    val = (p[..., known] * lam[known]).sum(-1) / np.maximum(mk, 1e-12)
    ok = (np.asarray(weight) >= min_weight) & (mk >= min_known)
    return np.where(ok, val, np.nan)


def lambda_cost(lam_cells, unknown: str, h: float, footprint: float = 0.25) -> np.ndarray:
    """J (H, W) [1/m] from Λ per cell (NaN = unknown, treated by the strategy of `plan.mtcn`)."""
    lc = np.asarray(lam_cells, np.float64)
    H, W = lc.shape
    unk = np.isnan(lc)
    idx = np.where(unk, M.UNKNOWN, np.arange(H * W).reshape(H, W))
    return np.asarray(M.class_cost(idx, np.nan_to_num(lc, nan=0.0).ravel(), unknown=unknown, footprint=footprint, h=h))


def cost_map(class_map, lam, unknown: str, h: float, footprint: float = 0.25) -> np.ndarray:
    """J (H, W) [1/m] from class indices (UNKNOWN = −1) and Λ per class (NaN: unknown class)."""
    cm = np.asarray(class_map).copy()
    lam = np.asarray(lam, np.float64)
    bad = np.isnan(lam)
    if bad.any():
        cm = np.where((cm >= 0) & bad[np.clip(cm, 0, len(lam) - 1)], M.UNKNOWN, cm)
    return np.asarray(M.class_cost(cm, np.nan_to_num(lam, nan=0.0), unknown=unknown, footprint=footprint, h=h))
