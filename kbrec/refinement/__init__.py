"""Refinement: an ontology's typical values, relation frequencies, occurrences, value correlations and neighbour
affinities re-estimated from labelled scenes, written as a separate, reviewable ontology with provenance (``kbrec
refine``).

Only the statistics load with the package (the command line reads ``DEFAULT_PRIOR_WEIGHT`` for its help); the
estimation, the writer and the report (matplotlib) load on first use, so that building the CLI stays light."""

import importlib

from kbrec.refinement._statistics import DEFAULT_PRIOR_WEIGHT

_LAZY = {"AffinityChange": "_affinities", "CorrelationChange": "_correlations", "OccurrenceChange": "_estimate",
         "Refinement": "_estimate", "RelationChange": "_estimate", "ValueChange": "_estimate", "estimate_refinement": "_estimate", "refined_graph": "_write",
         "write_refined": "_write", "refinement_table": "_report", "write_report": "_report"}

__all__ = ["DEFAULT_PRIOR_WEIGHT", *_LAZY]


def __getattr__(name: str) -> object:
    if name in _LAZY:
        return getattr(importlib.import_module(f"kbrec.refinement.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'kbrec.refinement' has no attribute {name!r}")
