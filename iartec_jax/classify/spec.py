"""Node-chain specifications (thesis §8.3.2, pySPACE-style): a YAML file read with yaml.safe_load.

    source: {window: 1.7, stride: 0.85, min_seconds: 2.0, too_short: skip, channels: common,
             constant_channels: drop, rate: null}
    node_chain:
      - node: NaN2Number              # or the short form  - NaN2Number: {value: 0.0}
        parameters: {value: 0.0}
      - node: Int2Float
      - node: ChannelNameSelector
        parameters: {include: ["*"], exclude: []}
      - node: Decimation
        parameters: {target_rate: 50}
      - node: Statistical_Features
        parameters: {order: 4, bands: 8, stats: [mean, std, min, max, median]}
      - node: GaussianFeatureNormalization
      - node: CrossValidationSplitter
        parameters: {splits: 5, seed: 0}
      - node: MultiClassLayer
        parameters: {strategy: ovr}
      - node: SVM
        parameters: {kernel: linear, C: [0.01, 0.1, 1.0], class_weight: balanced}
      - node: DecisionSmoothing       # causal mean of the decisions of the last k windows of a run
        parameters: {windows: 12}
      - node: PerformanceSink

Alternatives: a Spectrogram_Features node (per-channel log spectrograms: segment, hop [s], f_max
[Hz]) in place of Statistical_Features, and a CNN node (`classify.cnn`; it needs the spectrograms)
in place of the SVM — the built-in chain "cnn" (`load_spec("cnn")`, `--spec cnn`).

Every field is checked; an error names the spec file, the node (number and name) and the field.
Times in s, rates in Hz. Lists of C / gamma values are searched by inner run-grouped CV.
"""
from __future__ import annotations

import copy
from pathlib import Path

import yaml

from iartec_jax.io import read_text

ORDER = ["NaN2Number", "Int2Float", "ChannelNameSelector", "Decimation", "Statistical_Features",
         "Spectrogram_Features", "GaussianFeatureNormalization", "CrossValidationSplitter", "MultiClassLayer", "SVM",
         "CNN", "DecisionSmoothing", "PerformanceSink"]
FEATURE_NODES = ("Statistical_Features", "Spectrogram_Features")
ESTIMATOR_NODES = ("SVM", "CNN")
ALIASES = {"StatisticalFeatures": "Statistical_Features", "LinearSVM": "SVM", "LibSVMClassifier": "SVM",
           "SVMClassifier": "SVM", "LibLinearClassifier": "SVM", "Normalization": "GaussianFeatureNormalization"}
SOURCE = dict(window=1.7, stride=0.85, min_seconds=2.0, too_short="skip", channels="common",
              constant_channels="drop", rate=None)
PARAMS = {
    "NaN2Number": dict(value=0.0),
    "Int2Float": {},
    "ChannelNameSelector": dict(include=["*"], exclude=[]),
    "Decimation": dict(target_rate=None, passband=0.8, attenuation_db=70.0),
    "Statistical_Features": dict(order=4, bands=8, f_lo=0.5, stats=["mean", "std", "min", "max", "median"]),
    "Spectrogram_Features": dict(segment=0.32, hop=0.08, f_max=None),
    "GaussianFeatureNormalization": {},
    "CrossValidationSplitter": dict(splits=5, seed=0, inner_splits=5),
    "MultiClassLayer": dict(strategy="ovr"),
    "SVM": dict(kernel="linear", C=[0.001, 0.003, 0.01, 0.03, 0.1], gamma=["scale"], degree=3, coef0=0.0,
                class_weight="balanced", tol=1e-3, max_epochs=200),
    "CNN": dict(c1=16, c2=32, hidden=64, dropout=0.2, epochs=60, batch=64, lr=1e-3, weight_decay=1e-4, patience=8,
                seed=0),
    "DecisionSmoothing": dict(windows=12),
    "PerformanceSink": {},
}
# the default chain: statistical features and a linear SVM (the alternatives are opt-in nodes)
DEFAULT = dict(source=dict(SOURCE), node_chain=[dict(node=n, parameters=copy.deepcopy(p)) for n, p in PARAMS.items()
                                                if n not in ("Spectrogram_Features", "CNN")])
# the CNN chain: the default's source and time-series nodes, log spectrograms, the CNN node
CNN_CHAIN = dict(source=dict(SOURCE), node_chain=[dict(node=n, parameters=copy.deepcopy(p)) for n, p in PARAMS.items()
                                                  if n not in ("Statistical_Features", "SVM")])
BUILTIN = {"default": DEFAULT, "cnn": CNN_CHAIN}


class SpecError(ValueError):
    """A malformed node-chain specification (the message names the file, node and field)."""


def _num(where, name, v, lo=None, hi=None, integer=False, allow_none=False):
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and int(v) != v):
        raise SpecError(f"{where}: '{name}' must be {'an integer' if integer else 'a number'}, got {v!r}")
    if (lo is not None and not v > lo) or (hi is not None and not v <= hi) or v != v:
        raise SpecError(f"{where}: '{name}' = {v!r} is out of range ({lo}, {hi}]")
    return int(v) if integer else float(v)


def _choice(where, name, v, options):
    if v not in options:
        raise SpecError(f"{where}: '{name}' must be one of {', '.join(map(str, options))}, got {v!r}")
    return v


def _list(where, name, v, item=None):
    v = v if isinstance(v, list) else [v]
    return [item(x) if item else x for x in v]


def _check_node(where, name, p):
    if name == "NaN2Number":
        p["value"] = _num(where, "value", p["value"])
    elif name == "ChannelNameSelector":
        for k in ("include", "exclude"):
            p[k] = _list(where, k, p[k])
            if not all(isinstance(s, str) for s in p[k]):
                raise SpecError(f"{where}: '{k}' must be channel names or patterns (strings)")
    elif name == "Decimation":
        p["target_rate"] = _num(where, "target_rate", p["target_rate"], 0, allow_none=True)
        p["passband"] = _num(where, "passband", p["passband"], 0, 0.99)
        p["attenuation_db"] = _num(where, "attenuation_db", p["attenuation_db"], 20, 200)
    elif name == "Statistical_Features":
        p["order"] = _num(where, "order", p["order"], 0, 8, integer=True)
        p["bands"] = _num(where, "bands", p["bands"], -1, 64, integer=True)
        p["f_lo"] = _num(where, "f_lo", p["f_lo"], 0)
        p["stats"] = _list(where, "stats", p["stats"], lambda s: _choice(where, "stats", s, PARAMS[name]["stats"]))
    elif name == "Spectrogram_Features":
        p["segment"] = _num(where, "segment", p["segment"], 0)
        p["hop"] = _num(where, "hop", p["hop"], 0)
        p["f_max"] = _num(where, "f_max", p["f_max"], 0, allow_none=True)
    elif name == "CNN":
        for k in ("c1", "c2", "hidden"):
            p[k] = _num(where, k, p[k], 0, 1024, integer=True)
        p["epochs"] = _num(where, "epochs", p["epochs"], 0, 100000, integer=True)
        p["batch"] = _num(where, "batch", p["batch"], 0, 65536, integer=True)
        p["patience"] = _num(where, "patience", p["patience"], 0, 100000, integer=True)
        p["seed"] = _num(where, "seed", p["seed"], -1, None, integer=True)
        p["dropout"] = float(_num(where, "dropout", p["dropout"], -1e-12, 0.9))
        p["lr"] = _num(where, "lr", p["lr"], 0, 1.0)
        p["weight_decay"] = _num(where, "weight_decay", p["weight_decay"], -1e-12, 1.0)
    elif name == "CrossValidationSplitter":
        p["splits"] = _num(where, "splits", p["splits"], 1, 100, integer=True)
        p["inner_splits"] = _num(where, "inner_splits", p["inner_splits"], 1, 100, integer=True)
        p["seed"] = _num(where, "seed", p["seed"], -1, None, integer=True)
    elif name == "DecisionSmoothing":
        p["windows"] = _num(where, "windows", p["windows"], 0, 10000, integer=True)
    elif name == "MultiClassLayer":
        p["strategy"] = _choice(where, "strategy", p["strategy"], ("ovr", "ovo"))
    elif name == "SVM":
        p["kernel"] = _choice(where, "kernel", p["kernel"], ("linear", "rbf", "poly", "sigmoid"))
        p["C"] = _list(where, "C", p["C"], lambda c: _num(where, "C", c, 0))
        p["gamma"] = _list(where, "gamma", p["gamma"], lambda g: g if g in ("scale", "auto") else _num(where, "gamma", g, 0))
        p["degree"] = _num(where, "degree", p["degree"], 0, 10, integer=True)
        p["coef0"] = _num(where, "coef0", p["coef0"])
        p["tol"] = _num(where, "tol", p["tol"], 0)
        p["max_epochs"] = _num(where, "max_epochs", p["max_epochs"], 0, None, integer=True)
        if p["class_weight"] not in (None, "balanced"):
            raise SpecError(f"{where}: 'class_weight' must be null or balanced, got {p['class_weight']!r}")
    return p


def parse_spec(doc, source_name: str = "<spec>") -> dict:
    """A validated spec dict {source, nodes: {name: parameters}} from a parsed YAML document."""
    if doc is None:
        doc = {}
    if not isinstance(doc, dict):
        raise SpecError(f"{source_name}: the spec must be a mapping with 'source' and 'node_chain'")
    unknown = set(doc) - {"source", "node_chain"}
    if unknown:
        raise SpecError(f"{source_name}: unknown top-level field(s) {', '.join(sorted(map(str, unknown)))}")
    src = dict(SOURCE)
    given = doc.get("source") or {}
    if not isinstance(given, dict):
        raise SpecError(f"{source_name}: 'source' must be a mapping")
    for k, v in given.items():
        if k not in SOURCE:
            raise SpecError(f"{source_name}: source: unknown field '{k}' (known: {', '.join(SOURCE)})")
        src[k] = v
    w = f"{source_name}: source"
    src["window"] = _num(w, "window", src["window"], 0)
    src["stride"] = _num(w, "stride", src["stride"], 0)
    src["min_seconds"] = _num(w, "min_seconds", src["min_seconds"], -1e-12)
    src["rate"] = _num(w, "rate", src["rate"], 0, allow_none=True)
    src["too_short"] = _choice(w, "too_short", src["too_short"], ("skip", "error"))
    src["channels"] = _choice(w, "channels", src["channels"], ("common", "strict"))
    src["constant_channels"] = _choice(w, "constant_channels", src["constant_channels"], ("drop", "keep", "error"))
    src["min_seconds"] = max(src["min_seconds"], src["window"])
    chain = doc.get("node_chain", DEFAULT["node_chain"])
    if not isinstance(chain, list) or not chain:
        raise SpecError(f"{source_name}: 'node_chain' must be a non-empty list of nodes")
    nodes = {}
    for i, entry in enumerate(chain, 1):
        if isinstance(entry, str):
            name, params = entry, {}
        elif isinstance(entry, dict) and "node" in entry:
            extra = set(entry) - {"node", "parameters"}
            if extra:
                raise SpecError(f"{source_name}: node {i}: unknown field(s) {', '.join(sorted(extra))}")
            name, params = entry["node"], entry.get("parameters") or {}
        elif isinstance(entry, dict) and len(entry) == 1:
            (name, params), = entry.items()
            params = params or {}
        else:
            raise SpecError(f"{source_name}: node {i}: expected '- node: Name' with 'parameters', got {entry!r}")
        name = ALIASES.get(name, name)
        where = f"{source_name}: node {i} ({name})"
        if name not in PARAMS:
            raise SpecError(f"{source_name}: node {i}: unknown node {name!r} (known: {', '.join(ORDER)})")
        if name in nodes:
            raise SpecError(f"{where}: the node appears twice")
        if not isinstance(params, dict):
            raise SpecError(f"{where}: 'parameters' must be a mapping")
        for k in params:
            if k not in PARAMS[name]:
                raise SpecError(f"{where}: unknown parameter '{k}' (known: {', '.join(PARAMS[name]) or 'none'})")
        nodes[name] = _check_node(where, name, {**copy.deepcopy(PARAMS[name]), **params})
    order = [n for n in ORDER if n in nodes]
    if [n for n in nodes] != order:
        raise SpecError(f"{source_name}: nodes out of order: have {', '.join(nodes)}; expected the order "
                        f"{', '.join(order)}")
    for kind in (FEATURE_NODES, ESTIMATOR_NODES):
        have = [n for n in kind if n in nodes]
        if len(have) != 1:
            raise SpecError(f"{source_name}: the chain needs exactly one of the nodes {' or '.join(kind)}"
                            f"{', has ' + ' and '.join(have) if have else ''}")
    if "CNN" in nodes and "Spectrogram_Features" not in nodes:
        raise SpecError(f"{source_name}: the CNN node needs a Spectrogram_Features node (it convolves spectrograms)")
    for optional in ("CrossValidationSplitter", "MultiClassLayer", "GaussianFeatureNormalization",
                     "DecisionSmoothing"):
        nodes.setdefault(optional, copy.deepcopy(PARAMS[optional]) if optional != "GaussianFeatureNormalization" else None)
    return dict(source=src, nodes={n: nodes[n] for n in ORDER if n in nodes})


def load_spec(path=None) -> dict:
    """The validated spec of a YAML file, or a built-in chain: the default (path None or
    "default") or "cnn" (names of `BUILTIN`; a file of that name wins)."""
    if path is None:
        path = "default"
    if str(path) in BUILTIN and not Path(path).exists():
        return parse_spec(copy.deepcopy(BUILTIN[str(path)]), f"<built-in spec {path}>")
    path = Path(path)
    text = read_text(path, SpecError, "the spec")
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = f" line {mark.line + 1}:" if mark is not None else ""
        raise SpecError(f"{path}:{line} not valid YAML ({getattr(e, 'problem', e)})") from None
    return parse_spec(doc, str(path))
