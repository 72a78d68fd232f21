"""kbrec: recognise objects by joining a person's knowledge of a domain (an OWL ontology) with perception.

The public API is re-exported here; see the README for the ontology pattern and the command line.
"""

from importlib.metadata import PackageNotFoundError, version

from kbrec._errors import KbrecError, OntologyInconsistentError, OntologyLoadError, ReasonerUnavailableWarning
from kbrec.domain import DomainModel, describe, load_domain
from kbrec.kb import KnowledgeBase, check_consistency, load_ontology
from kbrec.validation import ValidationReport, validate

try:
    __version__ = version("kbrec")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without installing
    __version__ = "0.0.0"

__all__ = [
    "DomainModel",
    "KbrecError",
    "KnowledgeBase",
    "OntologyInconsistentError",
    "OntologyLoadError",
    "ReasonerUnavailableWarning",
    "ValidationReport",
    "__version__",
    "check_consistency",
    "describe",
    "load_domain",
    "load_ontology",
    "validate",
]
