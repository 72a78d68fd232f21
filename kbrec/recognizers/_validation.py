"""Parameter and input checks shared by the recognisers (STYLE rules 4 and 5)."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["check_params", "check_graphs"]


def check_params(estimator: Any) -> None:
    """Check ``estimator``'s parameters against its ``_constraints``; name the parameter and the value."""
    name = type(estimator).__name__
    for param, allowed in estimator._constraints.items():
        value = getattr(estimator, param)
        alternatives = allowed if isinstance(allowed, list) else [allowed]
        if not any(_satisfies(value, a) for a in alternatives):
            raise ValueError(f"The {param!r} parameter of {name} must be {' or '.join(map(_describe, alternatives))}. "
                             f"Got {value!r}.")


def _satisfies(value: Any, allowed: Any) -> bool:
    """One constraint: a set of options (bools match only bools), or a (low, high) range of numbers."""
    if isinstance(allowed, set):
        return any(value == a and isinstance(value, bool) == isinstance(a, bool) for a in allowed)
    lo, hi = allowed
    return (isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
            and (lo is None or value >= lo) and (hi is None or value <= hi))  # NaN fails both


def _describe(allowed: Any) -> str:
    if isinstance(allowed, set):
        return "one of {" + ", ".join(repr(a) for a in sorted(allowed, key=repr)) + "}"
    lo, hi = allowed
    return f"a number >= {lo}" if hi is None else f"a number in [{lo}, {hi}]"


def check_reverse_features(graphs: Any) -> None:
    """Check that the edges' features read from their other end, where given, have a row per edge."""
    reverse = getattr(graphs, "reverse_edge_features", None)
    if reverse is not None and reverse.shape != graphs.edge_features.shape:
        raise ValueError(f"reverse_edge_features has shape {reverse.shape}, but edge_features {graphs.edge_features.shape}: "
                         "each edge's features read from its other end, one row per edge")


def check_graphs(estimator: Any, graphs: Any) -> None:
    """Check that graphs carry the features (by name and count) and classes the estimator was fitted on."""
    name = type(estimator).__name__
    if tuple(graphs.unary_names) != estimator.unary_names_:
        raise ValueError(f"X has {len(graphs.unary_names)} unary features {list(graphs.unary_names)}, but {name} expects "
                         f"{len(estimator.unary_names_)}: {list(estimator.unary_names_)}")
    pairwise = getattr(estimator, "pairwise_names_", None)
    if pairwise is not None and tuple(graphs.pairwise_names) != pairwise:
        raise ValueError(f"X has {len(graphs.pairwise_names)} pairwise features {list(graphs.pairwise_names)}, but {name} "
                         f"expects {len(pairwise)}: {list(pairwise)}")
    check_reverse_features(graphs)
    class_features = getattr(estimator, "class_feature_names_", None)
    if class_features is not None:
        given = tuple(graphs.class_feature_names) if graphs.class_features is not None else ()
        if given != class_features:
            raise ValueError(f"X has class features {list(given)} ({graphs.representation!r} representation), but "
                             f"{name} was fitted on {list(class_features)} ({estimator.representation_!r}); extract the "
                             f"features with FeatureExtractor(..., representation={estimator.representation_!r})")
    if graphs.confidence is not None and graphs.confidence.shape[1] != len(estimator.classes_):
        raise ValueError(f"confidence vectors have {graphs.confidence.shape[1]} entries, but {name} knows "
                         f"{len(estimator.classes_)} classes")
