"""``kbrec demo``: the main job. For now: load, validate and describe every shipped domain ontology."""

from __future__ import annotations

import sys
import time
import warnings

from kbrec._errors import KbrecError, ReasonerUnavailableWarning
from kbrec.domain import describe
from kbrec.validation import validate

__all__ = ["run_demo"]


def run_demo(domains: list[str], *, reasoner: str = "auto") -> int:
    """Validate and describe each domain; print a summary. Returns the exit code (0 when all are clean)."""
    status = 0
    summary = []
    for i, name in enumerate(domains, 1):
        print(f"[{i}/{len(domains)}] {name}: loading, validating (SHACL shapes + OWL reasoner) ...", file=sys.stderr, flush=True)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ReasonerUnavailableWarning)
                report = validate(name, reasoner=reasoner)  # type: ignore[arg-type]
            for w in caught:
                print(f"  note: {w.message}", file=sys.stderr)
        except KbrecError as exc:
            print(f"  error: {exc}", file=sys.stderr)
            status = 2
            continue
        seconds = time.perf_counter() - start
        print(report.format())
        print()
        if report.domain is not None:
            print(describe(report.domain))
            print()
        if not report.conforms:
            status = max(status, 1)
        reasoner_name = report.reasoner.reasoner if report.reasoner else "no reasoner"
        summary.append(f"  {name:<9} {'clean' if report.conforms else 'PROBLEMS':<9} {reasoner_name:<8} {seconds:5.2f} s")
    print("Summary:")
    print("\n".join(summary))
    return status
