"""The short-range (proprioceptive) terrain classifier (thesis ch. 5, §8.3): the pySPACE-style node
chain as a YAML spec, statistical features, JAX SVMs (linear and kernel; scikit-learn estimators),
run-grouped CV and grid search, backward sensor elimination, run datasets, models. Uses no other
room (`vision` uses its SVM)."""
from iartec_jax.classify import (chain, datasets, dual, features, model, nodes, novelty, protocol, report, select, spec, svm,
                                 validate)
from iartec_jax.classify.chain import Data, Model, cross_validate, extract, predict
from iartec_jax.classify.datasets import DatasetError, load_dataset, read_stream
from iartec_jax.classify.spec import SpecError, load_spec
from iartec_jax.classify.svm import KernelSVM, LinearSVM

__all__ = [n for n in dir() if not n.startswith("_")]
