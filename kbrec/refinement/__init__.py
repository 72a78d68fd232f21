"""Refinement: an ontology's typical values, relation frequencies and occurrences re-estimated from labelled scenes,
written as a separate, reviewable ontology with provenance (``kbrec refine``)."""

from kbrec.refinement._estimate import (DEFAULT_PRIOR_WEIGHT, OccurrenceChange, Refinement, RelationChange, ValueChange,
                                        estimate_refinement)
from kbrec.refinement._report import refinement_table, write_report
from kbrec.refinement._write import refined_graph, write_refined

__all__ = ["DEFAULT_PRIOR_WEIGHT", "OccurrenceChange", "Refinement", "RelationChange", "ValueChange", "estimate_refinement",
           "refined_graph", "refinement_table", "write_refined", "write_report"]
