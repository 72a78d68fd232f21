"""kbrec: recognise objects by joining a person's knowledge of a domain (an OWL ontology) with perception.

The public API is re-exported here; see the README for the ontology pattern and the command line.
"""

from importlib.metadata import PackageNotFoundError, version

from kbrec._errors import KbrecError, OntologyInconsistentError, OntologyLoadError, ReasonerUnavailableWarning
from kbrec.domain import DomainModel, describe, load_domain
from kbrec.kb import KnowledgeBase, check_consistency, load_ontology
from kbrec.validation import ValidationReport, validate

_LAZY = {"Recognition": "kbrec._pipeline", "recognize_cloud": "kbrec._pipeline", "recognize_scenes": "kbrec._pipeline",
         "World": "kbrec.anchoring", "Detections": "kbrec.anchoring"}


def __getattr__(name: str) -> object:
    """The recognition pipeline and the world model load open3d and scikit-learn, so they are imported on first use,
    keeping ``import kbrec`` (and every CLI command) light."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'kbrec' has no attribute {name!r}")


try:
    __version__ = version("kbrec")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without installing
    __version__ = "0.0.0"

__all__ = [
    "Detections",
    "DomainModel",
    "KbrecError",
    "KnowledgeBase",
    "OntologyInconsistentError",
    "OntologyLoadError",
    "ReasonerUnavailableWarning",
    "Recognition",
    "ValidationReport",
    "World",
    "__version__",
    "check_consistency",
    "describe",
    "load_domain",
    "load_ontology",
    "recognize_cloud",
    "recognize_scenes",
    "validate",
]
