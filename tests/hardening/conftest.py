"""Shared by the fuzz and fault-injection tests: repeatable Hypothesis settings and byte-level file mutations."""

from __future__ import annotations

from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

# The same examples on every run (derandomize) and no example database carried between runs, so CI is repeatable;
# no deadline, as the first example of a test pays for imports and caches.
FUZZ = settings(derandomize=True, database=None, deadline=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much,
                                       HealthCheck.function_scoped_fixture])


def fuzz(max_examples: int) -> settings:
    """FUZZ with this many examples."""
    return settings(FUZZ, max_examples=max_examples)


# Numbers a reader must survive: NaN, infinities, the float limits, and JSON integers beyond them.
NASTY_NUMBERS = (float("nan"), float("inf"), -float("inf"), 1.7976931348623157e308, -1.7976931348623157e308, 5e-324,
                 10**400, -(10**400), 2**63, -(2**63) - 1, 0, -0.0, 1e154, 1e300)


@st.composite
def mutated_bytes(draw: st.DrawFn, original: bytes) -> bytes:
    """``original`` after one to three edits: truncation, bit flips, random bytes spliced in or written over a stretch,
    a stretch deleted or repeated."""
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 3))):
        n = len(data)
        kind = draw(st.sampled_from(["truncate", "flip", "splice", "overwrite", "delete", "repeat"]))
        at = draw(st.integers(0, n))
        if kind == "truncate":
            del data[at:]
        elif kind == "flip" and n:
            for i in draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=8)):
                data[i] ^= 1 << draw(st.integers(0, 7))
        elif kind == "splice":
            data[at:at] = draw(st.binary(min_size=1, max_size=64))
        elif kind == "overwrite":
            chunk = draw(st.binary(min_size=1, max_size=64))
            data[at:at + len(chunk)] = chunk
        elif kind == "delete":
            del data[at:at + draw(st.integers(1, 256))]
        elif kind == "repeat":
            data[at:at] = data[at:at + draw(st.integers(1, 256))]
    return bytes(data)


def member_paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path (keys and indices) to a member of a JSON document, the document itself first."""
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += member_paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += member_paths(v, (*prefix, i))
    return out
