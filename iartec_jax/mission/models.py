"""The classifiers a mission uses: the shipped visual and proprioceptive models
(`iartec_jax/data/models/`, trained by experiments/train_mission_models.py, provenance in their
JSON) or a user's model files."""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

MODELS = Path(__file__).resolve().parent.parent / "data" / "models"


class Models(NamedTuple):
    visual: object      # vision.terrain.VisualModel
    proprio: object     # classify.chain.Model


def load_models(visual=None, proprio=None) -> Models:
    """Models from the given files (MODEL.json / MODEL.npz or their stem), shipped ones by default.
    Raises the model readers' errors (they name the file)."""
    from iartec_jax.classify import model as cmodel
    from iartec_jax.vision import model as vmodel

    v = vmodel.load(visual or MODELS / "visual")
    p = cmodel.load(proprio or MODELS / "proprio")
    return Models(v, p)
