"""The classifiers a mission uses: the shipped visual, proprioceptive (whole body) and per-foot
models (`iartec_jax/data/models/`, trained by experiments/train_mission_models.py, provenance in
their JSON) or a user's model files."""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

MODELS = Path(__file__).resolve().parent.parent / "data" / "models"


class Models(NamedTuple):
    """visual: vision.terrain.VisualModel; proprio: classify.chain.Model of the whole body's
    channels; feet: mission.feet.FeetModel (one chain per leg; the loop labels felt cells with it
    when present, else with `proprio`)."""

    visual: object
    proprio: object
    feet: object = None


def load_models(visual=None, proprio=None, feet=None) -> Models:
    """Models from the given files (MODEL.json / MODEL.npz or their stem; feet: a folder of
    `<leg>.{npz,json}`), shipped ones by default. Raises the model readers' errors (they name the file)."""
    from iartec_jax.classify import model as cmodel
    from iartec_jax.mission import feet as feet_mod
    from iartec_jax.vision import model as vmodel

    v = vmodel.load(visual or MODELS / "visual")
    p = cmodel.load(proprio or MODELS / "proprio")
    f = feet_mod.load(feet or MODELS / "feet")
    return Models(v, p, f)
