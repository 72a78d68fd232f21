"""Issue 9: features too large for float32 gave NaN potentials, and loopy BP then failed with an IndexError."""

import numpy as np
import pytest

from kbrec._errors import InferenceError
from kbrec.recognizers import CRFRecognizer, loopy_bp
from tests.recognizers.conftest import random_graphs


def test_huge_features_give_finite_marginals() -> None:
    rng = np.random.default_rng(0)
    train = random_graphs(rng, 20, 6, 8, 3, labels=rng.integers(0, 3, 120))
    model = CRFRecognizer(random_state=0).fit(train)
    test = random_graphs(rng, 2, 6, 8, 3)
    test.node_features[0] = 1e60   # overflow float32 once standardised and weighted
    test.edge_features[:3] = -1e45
    proba = model.predict_proba(test)
    assert np.isfinite(proba).all() and np.allclose(proba.sum(axis=1), 1.0)


def test_nan_potentials_are_an_inference_error() -> None:
    unary = np.zeros((3, 2))
    pairwise = np.zeros((2, 2, 2))
    pairwise[0, 0, 0] = np.nan
    with pytest.raises(InferenceError, match="finite log-potentials"):
        loopy_bp(unary, pairwise, np.array([[0, 1], [1, 2]]))
