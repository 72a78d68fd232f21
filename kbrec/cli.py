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


def _cmd_synth(args: argparse.Namespace) -> int:
    from kbrec.domain import load_domain
    from kbrec.synth import write_synthetic

    try:
        domain = load_domain(args.ontology)
        summary = write_synthetic(domain, args.n, args.output, random_state=args.seed, block_size=args.block_size,
                                  progress=not args.quiet)
    except KbrecError as exc:
        print(f"kbrec synth: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(summary)
    return EXIT_OK


def _cmd_scenes(args: argparse.Namespace) -> int:
    from kbrec.scenes import summarise_scene_file

    classes, resolve, domain = None, None, None
    try:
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
    except KbrecError as exc:
        print(f"kbrec scenes: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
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


def _cmd_train(args: argparse.Namespace) -> int:
    from kbrec.domain import load_domain
    from kbrec.recognizers import train

    if args.recognizer == "points":
        from kbrec._cli_perception import train_points

        try:
            return train_points(args, load_domain(args.ontology))
        except KbrecError as exc:
            print(f"kbrec train: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    if args.local:
        from kbrec._cli_perception import train_with_confidences

        if args.recognizer != "crf" or args.scenes:
            print("kbrec train: --local trains a CRF on synthetic scenes; drop --recognizer / --scenes", file=sys.stderr)
            return EXIT_BAD_INPUT
        try:
            return train_with_confidences(args, load_domain(args.ontology))
        except KbrecError as exc:
            print(f"kbrec train: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    params = {}
    if args.recognizer == "crf":
        params = {"inference": args.inference, "tying": args.tying}
    try:
        domain = load_domain(args.ontology)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model, report, _ = train(domain, scenes=args.scenes, n_scenes=args.n, random_state=args.seed,
                                     feature_set=args.features, recognizer=args.recognizer, **params)
        for w in caught:
            if issubclass(w.category, UserWarning):
                print(f"kbrec train: warning: {w.message}", file=sys.stderr)
        path = model.save(args.output, domain=domain, feature_set=report.feature_set)
    except (KbrecError, KeyError) as exc:
        print(f"kbrec train: {exc.args[0] if isinstance(exc, KeyError) else exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(report.format())
    print(f"  model written to {path}")
    return EXIT_OK


def _domain_for(args: argparse.Namespace, ontology_iri: str | None):
    """The ontology named by --ontology, or the shipped domain whose IRI the model or scene file names."""
    from kbrec.domain import load_domain

    if getattr(args, "ontology", None):
        return load_domain(args.ontology)
    for name in SHIPPED_DOMAINS:
        if ontology_iri and ontology_iri.rstrip("/").endswith(f"/{name}"):
            return load_domain(name)
    raise KbrecError(f"which ontology? the data names {ontology_iri or 'none'}, which is not a shipped domain: "
                     "pass --ontology FILE")


def _report_out(args: argparse.Namespace, report, command: str) -> None:
    from kbrec.evaluation import write_plots

    for line in report.context.get("skipped", []):
        print(f"kbrec {command}: skipped {line}", file=sys.stderr)
    if args.plots:
        for path in write_plots(report, args.plots):
            print(f"kbrec {command}: wrote {path}", file=sys.stderr)
    if args.json:
        json.dump(report.to_dict(), sys.stdout, indent=2)
        print()
    else:
        print(report.format())


def _cmd_eval(args: argparse.Namespace) -> int:
    from kbrec.evaluation import evaluate_model, load_label_map
    from kbrec.recognizers import load_model, train
    from kbrec.recognizers._model_io import load_model_file  # the metadata names the ontology to load

    try:
        label_map = load_label_map(args.label_map) if args.label_map else None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            if args.target.endswith(".npz"):
                meta, _ = load_model_file(args.target)
                domain = _domain_for(args, meta.get("ontology_iri"))
                model = load_model(args.target, domain=domain)
                context = {"evaluated": args.target, "protocol": "trained model"}
            else:
                from kbrec.domain import load_domain

                domain = load_domain(args.target)
                model, training, _ = train(domain, n_scenes=args.train_synthetic, random_state=args.seed,
                                           feature_set=args.features)
                print(training.format(), file=sys.stderr)
                context = {"evaluated": f"CRF trained on {args.train_synthetic} synthetic scenes (seed {args.seed})",
                           "protocol": "train on the ontology, test on the file"}
            report = evaluate_model(model, domain, args.scenes, label_map=label_map, skip_invalid=args.skip_invalid,
                                    context=context)
    except KbrecError as exc:
        print(f"kbrec eval: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if report.n_objects == 0:
        print(f"kbrec eval: {args.scenes}: nothing to score: none of its objects has a label (kbrec recognize "
              "labels unlabelled scenes; kbrec eval needs the true labels)", file=sys.stderr)
        return EXIT_NEGATIVE
    try:
        _report_out(args, report, "eval")
    except KbrecError as exc:
        print(f"kbrec eval: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def _cmd_cv(args: argparse.Namespace) -> int:
    from kbrec.evaluation import cross_validate, load_label_map
    from kbrec.scenes import read_header

    try:
        label_map = load_label_map(args.label_map) if args.label_map else None
        domain = _domain_for(args, None if args.ontology else read_header(args.scenes).get("domain"))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            report = cross_validate(domain, args.scenes, folds=args.folds, group_by=args.group_by, feature_set=args.features,
                                    label_map=label_map, skip_invalid=args.skip_invalid)
    except (KbrecError, ValueError) as exc:
        print(f"kbrec cv: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        _report_out(args, report, "cv")
    except KbrecError as exc:
        print(f"kbrec cv: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from kbrec.demo import run_demo

    try:
        return run_demo(args.domain, report=args.report, reasoner=args.reasoner, stops=args.stops, quick=args.quick)
    except KbrecError as exc:
        print(f"kbrec demo: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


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

    p = sub.add_parser("train", help="train a recogniser (CRF by default) from an ontology or labelled scenes",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Train on N synthetic scenes sampled from the ontology (the published method: no real data),\n"
                                   "or on a labelled scene file. The features come from one of the ontology's feature sets. The\n"
                                   "model file is .npz arrays plus JSON metadata (no pickle) naming the ontology, classes and features.",
                       epilog="examples:\n  kbrec train office -n 1500 --seed 0 -o office.npz\n"
                              "  kbrec train office --features '#1' -o office-unary.npz\n"
                              "  kbrec train tabletop --scenes labelled.jsonl --recognizer local -o local.npz\n"
                              "  kbrec train tabletop --recognizer points -n 120 -o points.npz\n"
                              "  kbrec train tabletop --local points.npz -n 1500 -o tabletop-conf.npz")
    p.add_argument("ontology", metavar="ONTOLOGY", help="ontology file or shipped domain name")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--scenes", metavar="FILE", help="labelled scene file to train on (instead of synthetic scenes)")
    source.add_argument("-n", type=int, default=1500, help="number of synthetic training scenes (default: 1500)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--features", metavar="SET", help="feature set: notation (#2), name or IRI (default: the domain's)")
    p.add_argument("--recognizer", default="crf",
                   help="crf (default), local, points (the point-cloud recogniser, trained on rendered synthetic frames), "
                        "or an installed plugin's name")
    p.add_argument("--views", type=int, default=2, help="points: camera views rendered per synthetic scene (default: 2)")
    p.add_argument("--local", metavar="POINTS.npz",
                   help="train the CRF to use this point recogniser's confidences (renders a confidence bank first)")
    p.add_argument("--bank-scenes", type=int, default=20, metavar="N",
                   help="with --local: synthetic scenes rendered (2 views each) for the confidence bank (default: 20)")
    p.add_argument("--inference", choices=["bp", "icm", "exact"], default="bp", help="CRF MAP inference (default: bp)")
    p.add_argument("--tying", choices=["full", "symmetric", "diagonal"], default="full", help="CRF pairwise weight tying")
    p.add_argument("-o", "--output", required=True, help="model file to write (.npz)")
    p.set_defaults(func=_cmd_train)

    eval_epilog = ("The JSON report holds micro and macro precision and recall, the F-measure (harmonic mean of the macro\n"
                   "values), per-class figures, the confusion matrix and what was evaluated (ontology, feature set, file).\n\n")
    p = sub.add_parser("eval", help="score a recogniser on a labelled scene file (text, JSON, PNG plots)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Evaluate a trained model (MODEL.npz) on labelled scenes, or train a CRF on synthetic scenes\n"
                                   "of an ontology first and then evaluate it (the published protocol: no real training data).",
                       epilog=eval_epilog + "examples:\n  kbrec eval office.npz --scenes test.jsonl --plots report/\n"
                              "  kbrec eval office --train-synthetic 1500 --scenes uma-offices.jsonl --json\n"
                              "  kbrec eval office.npz --scenes nyu.json --label-map nyu-to-office.json --skip-invalid")
    p.add_argument("target", metavar="MODEL|ONTOLOGY", help="a model file (.npz), or an ontology to train on first")
    p.add_argument("--scenes", required=True, metavar="FILE", help="labelled scene file to evaluate on")
    p.add_argument("--ontology", metavar="FILE", help="the model's ontology, when it is not a shipped domain")
    p.add_argument("--train-synthetic", type=int, default=1500, metavar="N", help="synthetic training scenes (default: 1500)")
    p.add_argument("--seed", type=int, default=0, help="seed for the synthetic training scenes (default: 0)")
    p.add_argument("--features", metavar="SET", help="feature set when training from an ontology (default: the domain's)")
    p.add_argument("--label-map", metavar="FILE", help='JSON object mapping your labels to classes, null to leave unscored')
    p.add_argument("--skip-invalid", action="store_true", help="skip bad scenes (listed on stderr) instead of stopping")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--plots", metavar="DIR", help="write confusion.png and per_class.png into DIR")
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("cv", help="cross-validate the CRF on labelled scenes (trained and tested on real data)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="K-fold cross-validation on a labelled scene file: train on the other folds, test on the\n"
                                   "held-out one, pool the predictions into one report. --group-by keeps scenes sharing a\n"
                                   "metadata value (a room, an office) in the same fold.",
                       epilog=eval_epilog + "examples:\n  kbrec cv --scenes uma-offices.jsonl --folds 5 --group-by office")
    p.add_argument("--scenes", required=True, metavar="FILE", help="labelled scene file")
    p.add_argument("--folds", type=int, default=5, help="number of folds (default: 5)")
    p.add_argument("--group-by", metavar="KEY", help="scene metadata field whose scenes must share a fold")
    p.add_argument("--ontology", metavar="FILE", help="ontology (default: the shipped domain the file's header names)")
    p.add_argument("--features", metavar="SET", help="feature set (default: the domain's)")
    p.add_argument("--label-map", metavar="FILE", help="JSON object mapping your labels to classes")
    p.add_argument("--skip-invalid", action="store_true", help="skip bad scenes instead of stopping")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--plots", metavar="DIR", help="write confusion.png and per_class.png into DIR")
    p.set_defaults(func=_cmd_cv)

    from kbrec._cli_perception import add_perception_commands

    add_perception_commands(sub)
    from kbrec._cli_simulate import add_simulate_command

    add_simulate_command(sub)
    from kbrec._cli_query import add_query_command, add_reason_command

    add_query_command(sub)
    add_reason_command(sub)
    from kbrec._cli_store import add_store_command

    add_store_command(sub)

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


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``kbrec`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    with warnings.catch_warnings(record=True) as caught:  # shown as one line each, without source lines
        warnings.simplefilter("default")
        code = int(args.func(args))
    _print_warnings(args.command, caught)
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
