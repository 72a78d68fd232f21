"""What the ``kbrec`` subcommand modules share: the exit codes and finding the ontology a model or file names."""

from __future__ import annotations

import argparse

from kbrec._errors import KbrecError
from kbrec._resources import SHIPPED_DOMAINS

__all__ = ["EXIT_BAD_INPUT", "EXIT_NEGATIVE", "EXIT_NOT_IMPLEMENTED", "EXIT_OK", "domain_for"]

EXIT_OK, EXIT_NEGATIVE, EXIT_BAD_INPUT, EXIT_NOT_IMPLEMENTED = 0, 1, 2, 3
"""0 ok, 1 a negative result (problems found, nothing to score), 2 bad input or a load error, 3 not implemented."""


def domain_for(args: argparse.Namespace, ontology_iri: str | None):
    """The ontology named by --ontology, or the shipped domain whose IRI the model or scene file names."""
    from kbrec.domain import load_domain

    if getattr(args, "ontology", None):
        return load_domain(args.ontology)
    for name in SHIPPED_DOMAINS:
        if ontology_iri and ontology_iri.rstrip("/").endswith(f"/{name}"):
            return load_domain(name)
    raise KbrecError(f"which ontology? the data names {ontology_iri or 'none'}, which is not a shipped domain: "
                     "pass --ontology FILE")
