"""The ``kbrec`` command line: thin subcommands over the public API, results to stdout, diagnostics to stderr.

Exit codes (``kbrec._cli_common``): 0 ok, 1 negative result (validation found problems), 2 bad input or load error,
3 not implemented. Each command module registers its subcommands (``add_*_command(subparsers)``); a command raises
``KbrecError`` (or ``ValueError``) for bad input, and :func:`main` prints it as one ``kbrec COMMAND: ...`` line on
stderr and exits 2; commands catch only what they must answer differently.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import warnings
from pathlib import Path

from kbrec import __version__
from kbrec._cli_common import EXIT_BAD_INPUT, EXIT_NEGATIVE, EXIT_OK
from kbrec._errors import KbrecError, ReasonerUnavailableWarning
from kbrec._resources import SHIPPED_DOMAINS, shipped_ontology

__all__ = ["main", "build_parser"]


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
  kbrec synth office -n 1500 -o office.jsonl  1500 synthetic training scenes, as a scene file
  kbrec scenes office.jsonl --domain office   validate a scene file and count its objects per class
  kbrec train office -n 1500 -o office.npz    train the CRF on 1500 synthetic scenes
  kbrec eval office.npz --scenes test.jsonl   precision, recall, F-measure, confusion matrix (--plots DIR)
  kbrec render tabletop -o table.ply          a synthetic depth frame of a table, with ground truth
  kbrec segment table.ply -o segments.jsonl   point cloud -> primitives (patches, boxes, the table top)
  kbrec recognize model.npz --cloud table.ply segment and recognise, with labels and probabilities
  kbrec simulate --plot frame.png             the waiter robot: anchoring, context beyond the view, Table I
  kbrec demo                                  the main job: the waiter robot's whole story, with a report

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

    model = load_domain(args.ontology)
    if args.json:
        json.dump(model.to_dict(), sys.stdout, indent=2)
        print()
    else:
        print(describe(model))
    return EXIT_OK


def _cmd_synth(args: argparse.Namespace) -> int:
    from kbrec.domain import load_domain
    from kbrec.synth import write_synthetic

    domain = load_domain(args.ontology)
    summary = write_synthetic(domain, args.n, args.output, random_state=args.seed, block_size=args.block_size,
                              progress=not args.quiet)
    print(summary)
    return EXIT_OK


def _cmd_scenes(args: argparse.Namespace) -> int:
    from kbrec.scenes import summarise_scene_file

    classes, resolve, domain = None, None, None
    if args.domain:
        from kbrec.domain import load_domain

        domain = load_domain(args.domain)
        classes = domain.class_names

        def resolve(label: str) -> str:
            try:
                return domain.resolve_class(label).name
            except KeyError:
                return label

    summary = summarise_scene_file(args.file, classes=classes, skip_invalid=args.skip_invalid, resolve_label=resolve,
                                   domain=domain)
    for line in summary["skipped"]:
        print(f"kbrec scenes: skipped {line}", file=sys.stderr)
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        print()
    else:
        print(f"{summary['file']}: {summary['scenes']} scenes, {summary['objects']} objects "
              f"({summary['unlabelled']} unlabelled, {summary['with_confidence']} with confidences), "
              f"{summary['edges']} edges in {summary['scenes_with_edges']} scenes that list them, "
              f"{summary['scenes_with_support']} with a support; {len(summary['skipped'])} skipped")
        for name, count in summary["objects_per_class"].items():
            print(f"  {name:<20} {count}")
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from kbrec.demo import run_demo

    return run_demo(args.domain, report=args.report, reasoner=args.reasoner, stops=args.stops, quick=args.quick)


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

    p = sub.add_parser("synth", help="sample synthetic training scenes from an ontology into a scene file",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Sample scenes with the four published steps: include each class with its occurrence\n"
                                   "probability, draw its typical values from truncated Gaussians, sample its relations and place\n"
                                   "the objects in 3-D so that the relations hold; edges join objects within the domain's context\n"
                                   "range. The output is a JSON Lines scene file (header line, then one scene per line).",
                       epilog="examples:\n  kbrec synth office -n 1500 --seed 0 -o office-1500.jsonl\n"
                              "  kbrec synth my_domain.owl -n 100000 -o big.jsonl --block-size 20000")
    p.add_argument("ontology", metavar="ONTOLOGY", help="ontology file or shipped domain name")
    p.add_argument("-n", type=int, default=1000, help="number of scenes (default: 1000)")
    p.add_argument("--seed", type=int, default=0, help="random seed; the same seed and -n give the same scenes (default: 0)")
    p.add_argument("-o", "--output", required=True, help="scene file to write (JSON Lines, written atomically)")
    p.add_argument("--block-size", type=int, default=10_000, help="scenes generated together, bounding memory (default: 10000)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_synth)

    p = sub.add_parser("scenes", help="validate a scene file and summarise what it holds",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Read a scene file (JSON Lines or one JSON document), validating every scene against the\n"
                                   "schema and the checks a schema cannot make (finite numbers, unique ids, known labels, edges\n"
                                   "between existing objects), and print counts per class. Each problem names its path.",
                       epilog="exit status: 0 readable, 2 problems (or, with --skip-invalid, only an unreadable file)\n\n"
                              "examples:\n  kbrec scenes office.jsonl\n  kbrec scenes my_dataset.json --domain office --skip-invalid")
    p.add_argument("file", metavar="FILE", help="scene file")
    p.add_argument("--domain", metavar="ONTOLOGY", help="check labels against this domain's classes (names, labels or IRIs)")
    p.add_argument("--skip-invalid", action="store_true", help="skip bad scenes, list them on stderr, and go on")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_cmd_scenes)

    from kbrec._cli_learn import add_learning_commands

    add_learning_commands(sub)
    from kbrec._cli_refine import add_refine_command

    add_refine_command(sub)
    from kbrec._cli_perception import add_perception_commands

    add_perception_commands(sub)
    from kbrec._cli_simulate import add_simulate_command

    add_simulate_command(sub)
    from kbrec._cli_query import add_query_command, add_reason_command

    add_query_command(sub)
    add_reason_command(sub)
    from kbrec._cli_store import add_store_command

    add_store_command(sub)
    from kbrec._cli_replay import add_replay_command

    add_replay_command(sub)

    p = sub.add_parser("demo", help="the main job: the whole story on one domain (tabletop: the waiter robot)",
                       description="The whole story on one domain, on the embedded store, with nothing to download\n"
                                   "(about 2 minutes on 2 cores for the tabletop):\n"
                                   "  1. what the ontology knows (validated: SHACL + OWL reasoner + domain model);\n"
                                   "  2. train the point recogniser on rendered synthetic objects and the CRF on\n"
                                   "     synthetic scenes, from the ontology alone;\n"
                                   "  3. drive the waiter robot around a table it has never seen, frame by frame;\n"
                                   "  4. write the recognised table into the knowledge base, reason over it, and ask\n"
                                   "     which place settings are incomplete (SPARQL and the Python API);\n"
                                   "  5. write a report folder: frame pictures, confusion matrices, report.json,\n"
                                   "     world.owl (opens in Protege), the SPARQL queries, the store itself.\n"
                                   "Office and home tell the same story with rooms instead of a robot's world model.",
                       epilog="examples:\n  kbrec demo\n  kbrec demo --report /tmp/cafe --stops 12\n"
                              "  kbrec demo --domain office\n"
                              "  kbrec query --store demo-report/store demo-report/queries/incomplete-place-settings.rq",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--domain", choices=list(SHIPPED_DOMAINS), default="tabletop", help="the domain (default tabletop)")
    p.add_argument("--report", default="demo-report", metavar="DIR",
                   help="folder for the report and the store (default demo-report)")
    p.add_argument("--stops", type=int, default=8, help="frames of the waiter robot around the table (default 8)")
    p.add_argument("--quick", action="store_true", help="train on fewer frames and scenes (a smoke test, ~40 s)")
    p.add_argument("--reasoner", choices=["auto", "hermit", "owlrl", "none"], default="auto", help=reasoner_help)
    p.set_defaults(func=_cmd_demo)
    return parser


class _UntilReaderLeaves:
    """Standard output that, once its reader has gone (``kbrec recognize ... | head``), discards the rest instead of
    raising BrokenPipeError: the command still finishes its work, so a store write after the printed results is
    not lost, and no traceback follows the output."""

    def __init__(self, stream: object) -> None:
        self._stream = stream
        self._gone = False

    def write(self, text: str) -> int:
        if not self._gone:
            try:
                return self._stream.write(text)  # type: ignore[attr-defined, no-any-return]
            except BrokenPipeError:
                self._leave()
        return len(text)

    def flush(self) -> None:
        if not self._gone:
            try:
                self._stream.flush()  # type: ignore[attr-defined]
            except BrokenPipeError:
                self._leave()

    def _leave(self) -> None:
        self._gone = True
        try:  # the interpreter's own flush at exit then writes to nowhere instead of the closed pipe
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())  # type: ignore[attr-defined]
        except (AttributeError, OSError, ValueError):
            pass

    def __getattr__(self, name: str) -> object:
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``kbrec`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    stdout, sys.stdout = sys.stdout, _UntilReaderLeaves(sys.stdout)  # type: ignore[assignment]
    try:
        with warnings.catch_warnings(record=True) as caught:  # shown as one line each, without source lines
            warnings.simplefilter("default")
            try:
                code = int(args.func(args))
            except (KbrecError, ValueError) as exc:  # bad input: one line that names the file, the thing and the fix
                print(f"kbrec {args.command}: {exc}", file=sys.stderr)
                code = EXIT_BAD_INPUT
        _print_warnings(args.command, caught)
    finally:
        sys.stdout.flush()
        sys.stdout = stdout
    return code


def _print_warnings(command: str, caught: list[warnings.WarningMessage]) -> None:
    """Each distinct warning once, as ``kbrec COMMAND: warning: ...`` on stderr, with how often it came."""
    from collections import Counter

    counts = Counter(f"{w.category.__name__}: {w.message}" for w in caught
                     if not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning)))
    for text, n in counts.items():
        print(f"kbrec {command}: warning{f' (x{n})' if n > 1 else ''}: {text}", file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
