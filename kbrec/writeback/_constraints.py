"""The write-back constraints on anchors, vectorised (``check_anchors``): what every store checks before it writes
anything, fast at any number of anchors. The SHACL shapes (``shapes/writeback.ttl``) test the same constraints on
small writes (``_store``). Depends on no store, so every store module can import it.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from kbrec.anchoring import Anchor
from kbrec.scenes import COORDINATE_LIMIT

__all__ = ["check_anchors"]

_SAFE_ID = re.compile(r"[A-Za-z0-9._-]+")


def check_anchors(anchors: Sequence[Anchor]) -> list[str]:
    """The write-back constraints, vectorised: finite geometry within ``COORDINATE_LIMIT``, extents >= 0,
    probabilities in [0, 1] summing to 1,
    at least one observation, first seen <= last seen. Returns one line per problem."""
    problems: list[str] = []
    if not anchors:
        return problems
    ids = [a.id for a in anchors]
    problems += [f"anchor id {i!r} may only hold letters, digits, '.', '_' and '-' (it becomes part of an IRI)"
                 for i in ids if not _SAFE_ID.fullmatch(str(i))]
    if len(set(ids)) != len(ids):
        from collections import Counter

        repeated = [i for i, n in Counter(ids).items() if n > 1]
        problems.append(f"anchor ids are not unique: {', '.join(map(repr, repeated[:5]))}"
                        + (f" and {len(repeated) - 5} more" if len(repeated) > 5 else ""))
    c = np.array([a.centroid for a in anchors], float)
    e = np.array([a.extents for a in anchors], float)
    p = np.array([a.probability for a in anchors], float)
    sizes = np.array([len(a.distribution) for a in anchors])
    values = np.fromiter((v for a in anchors for v in a.distribution.values()), float, count=int(sizes.sum()))
    owner = np.repeat(np.arange(len(anchors)), sizes)
    bad_values = np.bincount(owner, weights=~(np.isfinite(values) & (values >= -1e-9)), minlength=len(anchors))
    sums = np.bincount(owner, weights=np.where(np.isfinite(values), values, 0.0), minlength=len(anchors))
    first = np.array([a.first_seen for a in anchors], float)
    last = np.array([a.last_seen for a in anchors], float)
    obs = np.array([a.observations for a in anchors])
    with np.errstate(invalid="ignore"):
        far = np.isfinite(c).all(axis=1) & (np.abs(c) > COORDINATE_LIMIT).any(axis=1)
        huge = np.isfinite(e).all(axis=1) & (e > COORDINATE_LIMIT).any(axis=1)
    checks = [(~np.isfinite(c).all(axis=1), "centroid is not finite"),
              (far, f"centroid is more than {COORDINATE_LIMIT:g} m from the origin (not metres?)"),
              (~np.isfinite(e).all(axis=1) | (e < 0).any(axis=1), "extents are not finite numbers >= 0"),
              (huge, f"extents are larger than {COORDINATE_LIMIT:g} m (not metres?)"),
              (~((p >= 0) & (p <= 1)), "recognition probability is not in [0, 1]"),
              ((bad_values > 0) | ~(np.abs(sums - 1) < 1e-3), "class distribution is not probabilities summing to 1"),
              (obs < 1, "has no observation"), (~(first <= last), "is last seen before it was first seen")]
    for bad, what in checks:
        problems += [f"anchor {ids[i]}: {what}" for i in np.flatnonzero(bad)]
    return problems
