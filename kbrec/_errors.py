"""One exception hierarchy for kbrec: every error says what was wrong, where, and what to do."""

from __future__ import annotations

__all__ = [
    "KbrecError",
    "OntologyLoadError",
    "OntologyInconsistentError",
    "ReasonerUnavailableWarning",
    "NotFittedError",
    "InferenceError",
    "ModelFileError",
    "ConvergenceWarning",
]


class KbrecError(Exception):
    """Base class of every error kbrec raises on purpose."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class OntologyLoadError(KbrecError, ValueError):
    """An ontology file could not be read, or its content breaks the kbrec ontology pattern.

    ``problems`` lists one line per problem; the message joins them under the file name.
    """

    def __init__(self, source: str, problems: list[str] | str) -> None:
        self.source = source
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        if len(self.problems) == 1:
            text = f"{source}: {self.problems[0]}"
        else:
            lines = "\n".join(f"  - {p}" for p in self.problems)
            text = f"{source}: {len(self.problems)} problems:\n{lines}"
        super().__init__(text)


class OntologyInconsistentError(KbrecError, ValueError):
    """A reasoner found the ontology inconsistent (no model satisfies its axioms)."""


class ReasonerUnavailableWarning(UserWarning):
    """HermiT could not run (no Java); the pure-Python OWL RL reasoner was used instead."""


class InferenceError(KbrecError, RuntimeError):
    """Inference cannot run as asked (e.g. exact inference on a graph too large for it)."""


class ModelFileError(KbrecError, ValueError):
    """A model file is corrupt, truncated, of an unknown version, or does not match the current ontology."""



def __getattr__(name: str) -> type:
    """``NotFittedError`` and ``ConvergenceWarning`` subclass scikit-learn's, which is slow to import: they are
    defined in ``kbrec._sklearn_errors`` and loaded on first use."""
    if name in ("NotFittedError", "ConvergenceWarning"):
        from kbrec import _sklearn_errors

        return getattr(_sklearn_errors, name)
    raise AttributeError(f"module 'kbrec._errors' has no attribute {name!r}")
