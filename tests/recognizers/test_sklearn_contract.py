"""scikit-learn's estimator contract, the subset that applies to estimators fitted on scene graphs: ``clone``,
``get_params`` / ``set_params`` (nested, with ``random_state``), a ``repr``, parameters untouched by ``__init__``,
and scikit-learn's own ``NotFittedError`` and ``ConvergenceWarning``. (``fit`` takes a ``GraphFeatures`` batch, not
an array, so scikit-learn's array-based checks do not apply.)"""

from __future__ import annotations

import pytest
import sklearn.exceptions
from sklearn.base import clone

from kbrec import load_domain
from kbrec._errors import ConvergenceWarning, KbrecError, NotFittedError
from kbrec.anchoring import AnchorMatcher
from kbrec.features import FeatureExtractor
from kbrec.perception import PointCloudRecognizer
from kbrec.recognizers import CRFRecognizer, LocalRecognizer
from kbrec.synth import generate_scenes

ESTIMATORS = [CRFRecognizer(context="none", random_state=3), LocalRecognizer(C=0.5), PointCloudRecognizer(alpha=2.0),
              AnchorMatcher(C=2.0, random_state=1)]


@pytest.mark.parametrize("estimator", ESTIMATORS, ids=lambda e: type(e).__name__)
def test_clone_and_params(estimator) -> None:
    copy = clone(estimator)
    assert type(copy) is type(estimator) and copy is not estimator
    assert copy.get_params() == estimator.get_params()
    params = estimator.get_params(deep=True)
    if "random_state" in params:
        assert copy.set_params(random_state=7).random_state == 7
    assert type(estimator).__name__ in repr(estimator)
    with pytest.raises(ValueError):
        copy.set_params(no_such_parameter=1)


def test_a_clone_is_unfitted_and_refits_alike() -> None:
    domain = load_domain("office")
    graphs = FeatureExtractor(domain).transform(generate_scenes(domain, 40, random_state=0))
    model = CRFRecognizer(context="none", random_state=0).fit(graphs)
    fresh = clone(model)
    with pytest.raises(sklearn.exceptions.NotFittedError):
        fresh.predict(graphs)
    assert (fresh.fit(graphs).predict(graphs) == model.predict(graphs)).all()


def test_errors_are_scikit_learns_too() -> None:
    assert issubclass(NotFittedError, sklearn.exceptions.NotFittedError) and issubclass(NotFittedError, KbrecError)
    assert issubclass(ConvergenceWarning, sklearn.exceptions.ConvergenceWarning)
    with pytest.raises(NotFittedError, match="not fitted"):
        LocalRecognizer().predict(None)
