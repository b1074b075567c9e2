"""Visual classifier models on disk: arrays in MODEL.npz (vocabularies, normalisation, SVM weights,
the reject option's density where the model has one), the rest in MODEL.json (format tag,
pipeline spec, classes, chosen C, `reject`: its threshold and quantile or null; a file without the
field, as every one before it, has none). No pickle; both files written atomically, the JSON
last."""
from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from iartec_jax.classify import nodes, svm
from iartec_jax.classify.model import paths, read, read_reject, reject_arrays, require, write
from iartec_jax.vision import terrain

FORMAT = "iartec-visual-model/1"


class ModelError(ValueError):
    """A missing or malformed visual model file (the message names the file and field)."""


def save(model: terrain.VisualModel, path, extra: dict | None = None):
    """Write MODEL.npz + MODEL.json; returns their paths."""
    arrays = {f"vocab_{i}": np.asarray(v) for i, v in enumerate(model.vocabs)}
    arrays.update(norm_mean=np.asarray(model.norm.mean), norm_scale=np.asarray(model.norm.scale),
                  w=np.asarray(model.estimator.model_.w), b=np.asarray(model.estimator.model_.b))
    rej_arrays, reject = reject_arrays(model.novelty)
    arrays.update(rej_arrays)
    meta = dict(format=FORMAT, spec=dataclasses.asdict(model.spec), classes=list(model.classes), params=model.params,
                multi_class=model.estimator.multi_class, n_vocabs=len(model.vocabs), reject=reject, **(extra or {}))
    return write(path, arrays, meta)


def load(path) -> terrain.VisualModel:
    """Read a model written by `save` (either file's path or their stem)."""
    meta, arr = read(path, FORMAT, "visual", ("spec", "classes", "params", "n_vocabs", "multi_class"), ModelError)
    js = paths(path)[1]
    if not isinstance(meta["spec"], dict):
        raise ModelError(f"{js}: spec: not a mapping")
    fields = {"texture": False} | meta["spec"]               # files before the texture block have none
    try:
        spec = terrain.VisualSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})
    except TypeError as e:
        raise ModelError(f"{js}: spec: {e}") from None
    require(arr, [f"vocab_{i}" for i in range(meta["n_vocabs"])] + ["norm_mean", "norm_scale", "w", "b"], path,
            ModelError)
    est = svm.LinearSVM.from_weights(arr["w"], arr["b"], len(meta["classes"]), meta["multi_class"],
                                     meta["params"].get("C", 1.0))
    norm = nodes.Normalization(jnp.asarray(arr["norm_mean"]), jnp.asarray(arr["norm_scale"]))
    return terrain.VisualModel(spec, list(meta["classes"]), [arr[f"vocab_{i}"] for i in range(meta["n_vocabs"])],
                               norm, est, dict(meta["params"]), read_reject(meta, arr, path, ModelError))
