"""Node-chain specs: the default parses, both pySPACE entry forms and aliases work, and every bad
field is named with the file and node."""
import pytest
import yaml

from iartec_jax.classify import spec as S


def test_default_spec_round_trips_through_yaml(tmp_path):
    p = tmp_path / "chain.yaml"
    p.write_text(yaml.safe_dump(S.DEFAULT))
    assert S.load_spec(p) == S.load_spec()
    sp = S.load_spec()
    assert sp["nodes"]["SVM"]["kernel"] == "linear" and sp["source"]["window"] == 1.7


def test_short_form_aliases_and_defaults(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("source: {window: 2.0, stride: 1.0}\nnode_chain:\n  - NaN2Number: {value: -1}\n"
                 "  - StatisticalFeatures: {order: 2, bands: 0}\n"
                 "  - LibSVMClassifier: {kernel: rbf, C: 1, gamma: [0.1, scale]}\n")
    sp = S.load_spec(p)
    assert sp["nodes"]["NaN2Number"]["value"] == -1.0
    assert sp["nodes"]["SVM"]["C"] == [1.0] and sp["nodes"]["SVM"]["gamma"] == [0.1, "scale"]
    assert sp["nodes"]["GaussianFeatureNormalization"] is None          # not in the chain: off
    assert sp["nodes"]["DecisionSmoothing"]["windows"] == 12
    assert sp["source"]["min_seconds"] == 2.0                           # at least one window


@pytest.mark.parametrize("text,match", [
    ("node_chain:\n  - Decimation: {target: 5}\n", r"node 1 \(Decimation\): unknown parameter 'target'"),
    ("node_chain:\n  - Statistical_Features: {order: 2.5}\n  - SVM: {}\n",
     r"node 1 \(Statistical_Features\): 'order' must be an integer"),
    ("node_chain:\n  - Statistical_Features: {}\n  - SVM: {C: -1}\n", r"node 2 \(SVM\): 'C' = -1"),
    ("node_chain:\n  - Statistical_Features: {}\n  - SVM: {kernel: cubic}\n", r"'kernel' must be one of"),
    ("node_chain:\n  - Foo: {}\n", r"node 1: unknown node 'Foo'"),
    ("node_chain:\n  - SVM: {}\n  - Statistical_Features: {}\n", r"out of order"),
    ("node_chain:\n  - SVM: {}\n", r"needs exactly one of the nodes Statistical_Features or Spectrogram_Features"),
    ("source: {window: 0}\n", r"source: 'window' = 0"),
    ("source: {stride: 1, windw: 2}\n", r"source: unknown field 'windw'"),
    ("bogus: 1\n", r"unknown top-level field"),
    ("node_chain: [\n", r"line \d+: not valid YAML"),
])
def test_bad_specs_name_file_node_and_field(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(S.SpecError, match=match) as e:
        S.load_spec(p)
    assert str(p) in str(e.value)


def test_missing_spec_file(tmp_path):
    with pytest.raises(S.SpecError, match="cannot read"):
        S.load_spec(tmp_path / "nope.yaml")
