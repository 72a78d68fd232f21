"""Parameter and input checks shared by the recognisers (STYLE rules 4 and 5)."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["check_params", "check_graphs"]


def check_params(estimator: Any) -> None:
    """Check ``estimator``'s parameters against its ``_parameter_constraints``; name the parameter and the value."""
    name = type(estimator).__name__
    for param, allowed in estimator._parameter_constraints.items():
        value = getattr(estimator, param)
        if isinstance(allowed, set):
            if value not in allowed:
                options = "{" + ", ".join(repr(a) for a in sorted(allowed)) + "}"
                raise ValueError(f"The {param!r} parameter of {name} must be one of {options}. Got {value!r}.")
        else:
            lo, hi = allowed
            if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(value, bool) \
                    or (lo is not None and not value >= lo) or (hi is not None and not value <= hi):  # NaN fails both
                bounds = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
                raise ValueError(f"The {param!r} parameter of {name} must be a number {bounds}. Got {value!r}.")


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
    if graphs.confidence is not None and graphs.confidence.shape[1] != len(estimator.classes_):
        raise ValueError(f"confidence vectors have {graphs.confidence.shape[1]} entries, but {name} knows "
                         f"{len(estimator.classes_)} classes")
