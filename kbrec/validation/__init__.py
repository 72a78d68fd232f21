"""Validation of ontologies against the kbrec pattern: SHACL shapes, OWL reasoning, domain-model derivation."""

from kbrec.validation._report import Problem, ValidationReport
from kbrec.validation._validate import validate, validate_with_shapes

__all__ = ["Problem", "ValidationReport", "validate", "validate_with_shapes"]
