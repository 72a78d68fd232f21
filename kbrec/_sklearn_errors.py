"""The two exceptions kbrec shares with scikit-learn, subclassing its own, so that code written for scikit-learn's
estimators catches kbrec's too. They live apart from ``kbrec._errors`` because importing scikit-learn takes a
second: ``kbrec._errors`` hands them out on first use, and commands that never fit a model never pay for it."""

from __future__ import annotations

from sklearn.exceptions import ConvergenceWarning as _SklearnConvergenceWarning
from sklearn.exceptions import NotFittedError as _SklearnNotFittedError

from kbrec._errors import KbrecError

__all__ = ["ConvergenceWarning", "NotFittedError"]


class NotFittedError(KbrecError, _SklearnNotFittedError):
    """A recogniser was asked to predict before ``fit`` (or ``load``); also scikit-learn's ``NotFittedError``."""


class ConvergenceWarning(_SklearnConvergenceWarning):
    """An optimiser or message-passing run stopped before converging; also scikit-learn's ``ConvergenceWarning``."""
