"""What the ``kbrec`` subcommand modules share: the exit codes and finding the ontology a model or file names."""

from __future__ import annotations

import argparse

from kbrec._errors import KbrecError
from kbrec._resources import SHIPPED_DOMAINS

__all__ = ["EXIT_BAD_INPUT", "EXIT_NEGATIVE", "EXIT_NOT_IMPLEMENTED", "EXIT_OK", "domain_for", "recognition_inputs"]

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


def recognition_inputs(args: argparse.Namespace, command: str):
    """What ``recognize`` and ``replay`` start from: (domain, MODEL, the --local point recogniser or None, the
    --store or None). The model's metadata names the ontology; the store is opened first, so that a held lock or a
    server that is down is found before the work, not after it."""
    from kbrec._cli_store import open_cli_store
    from kbrec.perception import PointCloudRecognizer
    from kbrec.recognizers import load_model
    from kbrec.recognizers.model_file import read_model_metadata

    domain = domain_for(args, read_model_metadata(args.model).get("ontology_iri"))
    model = load_model(args.model, domain=domain)
    local = PointCloudRecognizer.load(args.local, domain=domain) if args.local else None
    store = open_cli_store(command, args.store, timeout=args.timeout) if args.store else None
    return domain, model, local, store
