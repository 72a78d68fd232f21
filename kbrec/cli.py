"""The ``kbrec`` command line: thin subcommands over the public API, results to stdout, diagnostics to stderr.

Exit codes: 0 ok, 1 negative result (validation found problems), 2 bad input or load error, 3 not implemented.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

from kbrec import __version__
from kbrec._errors import KbrecError, ReasonerUnavailableWarning
from kbrec._resources import SHIPPED_DOMAINS, shipped_ontology

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_NEGATIVE, EXIT_BAD_INPUT, EXIT_NOT_IMPLEMENTED = 0, 1, 2, 3

_DESCRIPTION = """\
kbrec recognises the objects around a robot by joining what a person knows about a place (an OWL ontology
edited in Protégé) with what the robot perceives. The ontology is the system of record: classes, their
typical sizes and heights and how much these vary, how often they occur, and which objects are near, on or
under which.

Shipped domains (usable wherever an ONTOLOGY is asked for): office, home, tabletop.
"""

_EPILOG = """\
examples:
  kbrec validate office                       check a shipped ontology (shapes + HermiT + domain model)
  kbrec validate ontologies/ my_domain.owl    check every .owl file of a folder, and one of your own
  kbrec domain tabletop                       what kbrec knows about the restaurant table
  kbrec domain office --json > office.json    the same as JSON, for scripts
  kbrec demo                                  the main job: validate and describe every shipped domain

Run 'kbrec COMMAND --help' for a command's options.
"""


def _paths(items: list[str]) -> list[Path]:
    out: list[Path] = []
    for item in items:
        path = shipped_ontology(item)
        if path.is_dir():
            out.extend(sorted(p for p in path.glob("*.owl")))
        else:
            out.append(path)
    return out


def _cmd_validate(args: argparse.Namespace) -> int:
    from kbrec.validation import validate

    paths = _paths(args.paths)
    if not paths:
        print("kbrec validate: no .owl files found in " + ", ".join(args.paths), file=sys.stderr)
        return EXIT_BAD_INPUT
    worst, reports = EXIT_OK, []
    for path in paths:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ReasonerUnavailableWarning)
                report = validate(path, reasoner=args.reasoner)
            for w in caught:
                print(f"kbrec validate: {w.message}", file=sys.stderr)
        except KbrecError as exc:
            print(f"kbrec validate: {exc}", file=sys.stderr)
            worst = max(worst, EXIT_BAD_INPUT)
            reports.append({"path": str(path), "conforms": False, "error": str(exc)})
            continue
        if not report.conforms:
            worst = max(worst, EXIT_NEGATIVE)
        if args.json:
            reports.append({"path": report.path, "conforms": report.conforms, "checks": list(report.checks),
                            "problems": [{"file": p.file, "subject": p.subject, "message": p.message, "check": p.check,
                                          "severity": p.severity} for p in report.problems]})
        else:
            print(report.format())
    if args.json:
        json.dump(reports, sys.stdout, indent=2)
        print()
    return worst


def _cmd_domain(args: argparse.Namespace) -> int:
    from kbrec.domain import describe, load_domain

    try:
        model = load_domain(args.ontology)
    except KbrecError as exc:
        print(f"kbrec domain: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.json:
        json.dump(model.to_dict(), sys.stdout, indent=2)
        print()
    else:
        print(describe(model))
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from kbrec.demo import run_demo

    return run_demo(domains=args.domain or list(SHIPPED_DOMAINS), reasoner=args.reasoner)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``kbrec`` command (exposed for documentation and tests)."""
    parser = argparse.ArgumentParser(prog="kbrec", description=_DESCRIPTION, epilog=_EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"kbrec {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    reasoner_help = ("OWL reasoner: 'auto' (HermiT when Java is found, else owlrl, and it says so), 'hermit', "
                     "'owlrl' (pure Python, OWL 2 RL only) or 'none' (default: auto)")
    p = sub.add_parser("validate", help="check ontologies against the kbrec pattern (SHACL shapes, OWL reasoner, domain model)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Check each ontology file: the SHACL shapes in shapes/ontology.ttl (every recognised class has a\n"
                                   "frequency of occurrence, every typical value is a number with a variability, relation frequencies\n"
                                   "and feature sets are valid), consistency under an OWL reasoner, and that kbrec can derive its\n"
                                   "domain model. Each problem names the file, the class or individual, what is wrong and how to fix it.",
                       epilog="exit status: 0 all clean, 1 problems found, 2 a file could not be read\n\n"
                              "examples:\n  kbrec validate office home tabletop\n  kbrec validate --reasoner owlrl my_domain.owl")
    p.add_argument("paths", nargs="+", metavar="PATH", help="ontology file, folder of .owl files, or shipped domain name")
    p.add_argument("--reasoner", choices=["auto", "hermit", "owlrl", "none"], default="auto", help=reasoner_help)
    p.add_argument("--json", action="store_true", help="print a JSON list of reports instead of text")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("domain", help="print the domain model kbrec derives from an ontology",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Load an ontology with its imports (offline, through catalog-v001.xml) and print the domain\n"
                                   "model that the SPARQL queries in kbrec/queries derive from it: classes with occurrence\n"
                                   "probabilities, typical values as mean ± standard deviation, relations with probabilities,\n"
                                   "features and feature sets.",
                       epilog="examples:\n  kbrec domain office\n  kbrec domain my_domain.owl --json")
    p.add_argument("ontology", metavar="ONTOLOGY", help="ontology file or shipped domain name (office, home, tabletop)")
    p.add_argument("--json", action="store_true", help="print the domain model as JSON")
    p.set_defaults(func=_cmd_domain)

    p = sub.add_parser("demo", help="the main job: validate every shipped ontology and print its domain model",
                       description="Run kbrec's main job on the shipped domains. At this stage it loads, validates and describes\n"
                                   "each ontology; later stages add scene synthesis, training and recognition.",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--domain", action="append", choices=list(SHIPPED_DOMAINS), help="only this domain (repeatable)")
    p.add_argument("--reasoner", choices=["auto", "hermit", "owlrl", "none"], default="auto", help=reasoner_help)
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``kbrec`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
