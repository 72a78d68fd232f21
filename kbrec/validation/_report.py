"""Validation problems in a person's words, and the report that collects them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from kbrec.domain import DomainModel
from kbrec.kb import ReasonerResult

__all__ = ["Problem", "ValidationReport"]

Severity = Literal["violation", "warning", "info"]


@dataclass(frozen=True, slots=True)
class Problem:
    """One thing wrong with an ontology: where (file, subject), what, and how to fix it."""

    file: str
    subject: str
    message: str
    check: Literal["shapes", "reasoner", "domain model"]
    severity: Severity = "violation"

    def __str__(self) -> str:
        return f"{self.file}: {self.subject}: {self.message}" if self.subject else f"{self.file}: {self.message}"


@dataclass(frozen=True, slots=True)
class ValidationReport:
    """Outcome of ``kbrec.validate`` for one ontology file."""

    path: str
    problems: tuple[Problem, ...]
    reasoner: ReasonerResult | None = None
    domain: DomainModel | None = None
    checks: tuple[str, ...] = field(default=())

    @property
    def conforms(self) -> bool:
        """True when no check found a violation (warnings do not count)."""
        return not any(p.severity == "violation" for p in self.problems)

    def format(self) -> str:
        """Multi-line text: one line per problem, then what was checked."""
        lines = [f"{self.path}: {'OK' if self.conforms else f'{len(self.problems)} problem(s)'}"]
        lines += [f"  [{p.check}] {p.severity}: {p.subject + ': ' if p.subject else ''}{p.message}" for p in self.problems]
        if self.reasoner is not None:
            r = self.reasoner
            state = "consistent" if r.consistent else "INCONSISTENT"
            extra = f", {len(r.unsatisfiable_classes)} unsatisfiable class(es)" if r.unsatisfiable_classes else ""
            lines.append(f"  reasoner: {r.reasoner} says {state}{extra} ({r.seconds:.2f} s){'; ' + r.note if r.note else ''}")
        if self.domain is not None:
            d = self.domain
            lines.append(f"  domain model: {len(d.recognisable_classes)} classes, {len(d.typical_values)} typical values, "
                         f"{len(d.relations)} relations, {len(d.features)} features, {len(d.feature_sets)} feature sets"
                         + (f", {len(d.affinities)} neighbour affinities" if d.affinities else ""))
        return "\n".join(lines)
