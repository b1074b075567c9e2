"""Visual classifier models on disk: arrays in MODEL.npz (vocabularies, normalisation, SVM weights),
the rest in MODEL.json (format tag, pipeline spec, classes, chosen C). No pickle; both files
written atomically, the JSON last."""
from __future__ import annotations

import dataclasses
import io

import jax.numpy as jnp
import numpy as np

from iartec_jax.classify import nodes, svm
from iartec_jax.classify.model import paths
from iartec_jax.io import atomic_write_bytes, atomic_write_json, read_json
from iartec_jax.vision import terrain

FORMAT = "iartec-visual-model/1"


class ModelError(ValueError):
    """A missing or malformed visual model file (the message names the file and field)."""


def save(model: terrain.VisualModel, path, extra: dict | None = None):
    """Write MODEL.npz + MODEL.json; returns their paths."""
    npz, js = paths(path)
    arrays = {f"vocab_{i}": np.asarray(v) for i, v in enumerate(model.vocabs)}
    arrays.update(norm_mean=np.asarray(model.norm.mean), norm_scale=np.asarray(model.norm.scale),
                  w=np.asarray(model.estimator.model_.w), b=np.asarray(model.estimator.model_.b))
    meta = dict(format=FORMAT, spec=dataclasses.asdict(model.spec), classes=list(model.classes), params=model.params,
                multi_class=model.estimator.multi_class, n_vocabs=len(model.vocabs), **(extra or {}))
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(npz, buf.getvalue())
    atomic_write_json(js, meta)
    return npz, js


def load(path) -> terrain.VisualModel:
    """Read a model written by `save` (either file's path or their stem)."""
    npz, js = paths(path)
    meta = read_json(js, ModelError, "model metadata")
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelError(f"{js}: not a visual model (expected format {FORMAT!r})")
    for k in ("spec", "classes", "params", "n_vocabs", "multi_class"):
        if k not in meta:
            raise ModelError(f"{js}: field '{k}' missing")
    try:
        spec = terrain.VisualSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in meta["spec"].items()})
    except TypeError as e:
        raise ModelError(f"{js}: spec: {e}") from None
    try:
        with np.load(npz, allow_pickle=False) as z:
            arr = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise ModelError(f"{npz}: cannot read model arrays ({e})") from None
    need = [f"vocab_{i}" for i in range(meta["n_vocabs"])] + ["norm_mean", "norm_scale", "w", "b"]
    missing = [k for k in need if k not in arr]
    if missing:
        raise ModelError(f"{npz}: array(s) {', '.join(missing)} missing")
    est = svm.LinearSVM(C=meta["params"].get("C", 1.0), multi_class=meta["multi_class"])
    est.model_ = svm.LinearModel(jnp.asarray(arr["w"]), jnp.asarray(arr["b"]))
    est.coef_, est.intercept_ = arr["w"], arr["b"]
    est.classes_ = np.arange(len(meta["classes"]))
    norm = nodes.Normalization(jnp.asarray(arr["norm_mean"]), jnp.asarray(arr["norm_scale"]))
    return terrain.VisualModel(spec, list(meta["classes"]), [arr[f"vocab_{i}"] for i in range(meta["n_vocabs"])],
                               norm, est, dict(meta["params"]))
