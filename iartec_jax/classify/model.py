"""Trained node-chain models on disk: arrays in `MODEL.npz`, everything else (spec, classes,
channels, rate [Hz], hyper-parameters, format tag) in `MODEL.json`. No pickle: both files are
plain data, loadable without running code. Both are written atomically (npz first, JSON last, so a
JSON file always describes a complete npz)."""
from __future__ import annotations

import io
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from iartec_jax.classify import chain, cnn, nodes, svm
from iartec_jax.io import atomic_write_bytes, atomic_write_json, read_json

FORMAT = "iartec-proprio-model/1"


class ModelError(ValueError):
    """A missing or malformed model file (the message names the file and field)."""


def paths(path) -> tuple[Path, Path]:
    """(MODEL.npz, MODEL.json) for a model path given with or without either suffix."""
    p = Path(path)
    if p.suffix in (".npz", ".json"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".npz"), p.with_name(p.name + ".json")


def write(path, arrays: dict, meta: dict) -> tuple[Path, Path]:
    """Write arrays to MODEL.npz and meta to MODEL.json atomically (npz first, JSON last); meta is
    checked to be JSON before anything is written. Shared by every model kind."""
    npz, js = paths(path)
    json.dumps(meta)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(npz, buf.getvalue())
    atomic_write_json(js, meta)
    return npz, js


def read(path, fmt: str, kind: str, fields, error: type[Exception]):
    """(meta, arrays) of a model written by `write`: the JSON must carry format `fmt` and every
    field of `fields`; arrays are loaded without pickle. Errors (class `error`) name the file."""
    npz, js = paths(path)
    meta = read_json(js, error, "model metadata")
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        got = meta.get("format") if isinstance(meta, dict) else None
        raise error(f"{js}: not a {kind} model (format {got!r}, expected {fmt!r})")
    for k in fields:
        if k not in meta:
            raise error(f"{js}: field '{k}' missing")
    try:
        with np.load(npz, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise error(f"{npz}: cannot read model arrays ({e})") from None
    return meta, arrays


def require(arrays: dict, names, path, error: type[Exception]) -> None:
    missing = [k for k in names if k not in arrays]
    if missing:
        raise error(f"{paths(path)[0]}: array(s) {', '.join(missing)} missing")


def save(model: chain.Model, path, extra: dict | None = None) -> tuple[Path, Path]:
    """Write the model; `extra` (e.g. the cross-validation summary) goes into the JSON."""
    est = model.estimator
    arrays = {}
    if model.norm is not None:
        arrays["norm_mean"], arrays["norm_scale"] = np.asarray(model.norm.mean), np.asarray(model.norm.scale)
    if isinstance(est, cnn.CNN):
        kind = "cnn"
        arrays.update({f"cnn_{k}": np.asarray(v) for k, v in est.params_._asdict().items()})
        hyper = dict(arch=est.arch_._asdict(), settings=est.get_params())
        hyper["settings"]["shape"] = list(est.shape)
    elif isinstance(est, svm.LinearSVM):
        kind = "linear"
        arrays["w"], arrays["b"] = np.asarray(est.model_.w), np.asarray(est.model_.b)
        hyper = dict(multi_class=est.multi_class)
    else:
        kind = "kernel"
        m = est.model_
        arrays.update(X=np.asarray(m.X), coef=np.asarray(m.coef), b=np.asarray(m.b))
        hyper = dict(multi_class=est.multi_class, kernel=m.kernel, gamma=float(m.gamma), degree=int(m.degree),
                     coef0=float(m.coef0), bias_k=float(m.bias_k))
    rej_arrays, reject = reject_arrays(model.novelty)
    arrays.update(rej_arrays)
    meta = dict(format=FORMAT, estimator=kind, hyper=hyper, reject=reject, classes=list(model.classes),
                channels=list(model.channels), rate=model.rate, params=model.params, spec=model.spec, search=model.search,
                feature_names=list(model.feature_names), arrays=sorted(arrays), **(extra or {}))
    return write(path, arrays, meta)


def load(path) -> chain.Model:
    """Read a model written by `save` (either file's path, or the common stem)."""
    meta, arr = read(path, FORMAT, "proprioceptive", ("estimator", "hyper", "classes", "channels", "rate", "spec",
                                                      "params", "arrays"), ModelError)
    js = paths(path)[1]
    require(arr, meta["arrays"], path, ModelError)
    classes = np.asarray(meta["classes"])
    h = meta["hyper"]
    if meta["estimator"] == "linear":
        est = svm.LinearSVM.from_weights(arr["w"], arr["b"], len(classes), h["multi_class"], meta["params"].get("C", 1.0))
    elif meta["estimator"] == "kernel":
        est = svm.KernelSVM(C=meta["params"].get("C", 1.0), kernel=h["kernel"], gamma=h["gamma"], degree=h["degree"],
                            coef0=h["coef0"], multi_class=h["multi_class"])
        est.gamma_ = h["gamma"]
        est.model_ = svm.KernelModel(jnp.asarray(arr["X"]), jnp.asarray(arr["coef"]), jnp.asarray(arr["b"]),
                                     jnp.asarray(h["gamma"], jnp.float32), jnp.asarray(h["coef0"], jnp.float32),
                                     int(h["degree"]), h["kernel"], float(h["bias_k"]))
    elif meta["estimator"] == "cnn":
        try:
            arch = cnn.Arch(**h["arch"])
            params = cnn.CNNParams(*(jnp.asarray(arr[f"cnn_{k}"]) for k in cnn.CNNParams._fields))
            est = cnn.CNN.from_params(params, arch, dict(h["settings"], shape=tuple(h["settings"]["shape"])))
        except (KeyError, TypeError) as e:
            raise ModelError(f"{js}: hyper: malformed CNN description ({e})") from None
        if arch.n_classes != len(classes):
            raise ModelError(f"{js}: the CNN has {arch.n_classes} outputs for {len(classes)} classes")
    else:
        raise ModelError(f"{js}: unknown estimator {meta['estimator']!r}")
    est.classes_ = np.arange(len(classes))
    n_feat = len(meta.get("feature_names") or []) or None
    est.n_features_in_ = n_feat
    norm = nodes.Normalization(jnp.asarray(arr["norm_mean"]), jnp.asarray(arr["norm_scale"])) if "norm_mean" in arr else None
    from iartec_jax.classify.spec import SpecError, parse_spec
    try:
        spec = parse_spec(_as_doc(meta["spec"]), f"{js}: spec")
    except SpecError as e:
        raise ModelError(str(e)) from None
    return chain.Model(spec, list(meta["classes"]), list(meta["channels"]), float(meta["rate"]), norm, est,
                       dict(meta["params"]), list(meta.get("search", [])), list(meta.get("feature_names", [])),
                       read_reject(meta, arr, path))


def reject_arrays(nov) -> tuple[dict, dict | None]:
    """(arrays, the JSON field 'reject') storing a reject option (classify.novelty.Novelty; None:
    no arrays and None) in a model's files; `read_reject` reads them back."""
    if nov is None:
        return {}, None
    d = nov.density
    arrays = dict(reject_mean=np.asarray(d.norm.mean), reject_scale=np.asarray(d.norm.scale),
                  reject_means=np.asarray(d.means), reject_present=np.asarray(d.present),
                  reject_precision=np.asarray(d.precision))
    return arrays, dict(threshold=float(nov.threshold), quantile=float(nov.quantile), shrinkage=float(d.shrinkage))


def read_reject(meta: dict, arr: dict, path, error=None):
    """The stored reject option (classify.novelty.Novelty) of a model's files, or None (models
    without one); a malformed one raises `error` (default ModelError) naming the file."""
    from iartec_jax.classify import novelty

    error = error or ModelError
    r = meta.get("reject")
    if r is None:
        return None
    js = paths(path)[1]
    if not isinstance(r, dict) or not all(isinstance(r.get(k), (int, float)) for k in ("threshold", "quantile")):
        raise error(f"{js}: field 'reject' must hold a numeric threshold and quantile")
    names = ("reject_mean", "reject_scale", "reject_means", "reject_present", "reject_precision")
    require(arr, names, path, error)
    d = novelty.Density(nodes.Normalization(jnp.asarray(arr["reject_mean"]), jnp.asarray(arr["reject_scale"])),
                        jnp.asarray(arr["reject_means"]), jnp.asarray(arr["reject_present"]),
                        jnp.asarray(arr["reject_precision"]), jnp.asarray(r.get("shrinkage", 0.0), jnp.float32))
    return novelty.Novelty(d, float(r["threshold"]), float(r["quantile"]))


def _as_doc(spec: dict) -> dict:
    """A parsed spec back in the YAML document form (for re-validation)."""
    return dict(source=spec["source"], node_chain=[dict(node=n, parameters=p) for n, p in spec["nodes"].items()
                                                   if p is not None])
