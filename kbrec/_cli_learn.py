"""``kbrec train``, ``kbrec eval`` and ``kbrec cv``: training recognisers and measuring them on labelled scenes
(registered by :mod:`kbrec.cli`)."""

from __future__ import annotations

import argparse
import json
import sys

from kbrec._cli_common import EXIT_BAD_INPUT, EXIT_NEGATIVE, EXIT_OK, domain_for
from kbrec._cli_refine import add_prior_weight_option
from kbrec._errors import KbrecError

__all__ = ["add_learning_commands"]


def _feature_map(args: argparse.Namespace):
    from kbrec.scenes import load_feature_map

    return load_feature_map(args.feature_map) if getattr(args, "feature_map", None) else None


def _crf_params(args: argparse.Namespace, *, calibrated: bool = False) -> dict:
    """The CRF's parameters from the options. ``--cooccurrence auto`` stays 'auto' where the model's strength will be
    refitted on labelled scenes (``calibrated``: --calibrate-on, --refine, --refine-on; the training then takes
    'stated' if the ontology states affinities, see ``kbrec.evaluation.resolve_cooccurrence``) and is 'learned'
    otherwise: on synthetic held-out scenes alone a stated bias gets no strength."""
    auto = args.cooccurrence == "auto"
    cooccurrence = args.cooccurrence if not auto else "auto" if calibrated and args.training == "staged" else "learned"
    params = {"inference": args.inference, "tying": args.tying, "training": args.training, "context": args.context,
              "cooccurrence": cooccurrence}
    if args.training == "joint":
        params["calibrate"] = False
    return params


def _cmd_train(args: argparse.Namespace) -> int:
    from kbrec.domain import load_domain
    from kbrec.evaluation import resolve_cooccurrence
    from kbrec.recognizers import train

    if args.recognizer == "points":
        from kbrec._cli_perception import train_points

        return train_points(args, load_domain(args.ontology))
    if args.group_by and not args.calibrate_on:
        print("kbrec train: --group-by says which labelled scenes --calibrate-on holds out together; give "
              "--calibrate-on LABELLED.jsonl too, or drop --group-by", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.calibrate_on and (args.local or args.recognizer != "crf"):
        print("kbrec train: --calibrate-on refits a CRF's temperature; it does not apply to "
              + ("--local" if args.local else f"the {args.recognizer} recogniser"), file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.local:
        from kbrec._cli_perception import train_with_confidences

        if args.recognizer != "crf" or args.scenes:
            print("kbrec train: --local trains a CRF on synthetic scenes; drop --recognizer / --scenes", file=sys.stderr)
            return EXIT_BAD_INPUT
        return train_with_confidences(args, load_domain(args.ontology))
    try:
        domain = load_domain(args.ontology)
        params = resolve_cooccurrence(_crf_params(args, calibrated=bool(args.calibrate_on)), domain) \
            if args.recognizer == "crf" else {}
        model, report, _ = train(domain, scenes=args.scenes, n_scenes=args.n, random_state=args.seed,
                                 feature_set=args.features, recognizer=args.recognizer,
                                 representation=args.representation, missing_rate=args.missing_rate,
                                 feature_map=_feature_map(args), **params)
        if args.calibrate_on:
            calibration = _calibrate(args, model, domain, args.calibrate_on)
        path = model.save(args.output, domain=domain, feature_set=report.feature_set)
    except (KbrecError, KeyError) as exc:
        print(f"kbrec train: {exc.args[0] if isinstance(exc, KeyError) else exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(report.format())
    if hasattr(model, "selection_"):
        print(f"  {model.selection_.summary()}")
    if args.calibrate_on:
        print(f"  {calibration}")
    print(f"  model written to {path}")
    return EXIT_OK


def _strength(model) -> str:
    """What a CRF with a stated co-occurrence bias counts it at, to print; empty for any other model."""
    if getattr(model, "cooccurrence", "learned") != "stated":
        return ""
    return f"stated co-occurrence at strength {model.affinity_strength_:g}"


def _calibrate(args: argparse.Namespace, model, domain, scenes: str) -> str:
    """Refit a synthetic-trained CRF's temperature on the labelled scenes ``scenes``; what was done, to print."""
    from kbrec.evaluation import calibrate_on, labelled_scenes

    before = model.temperature_
    batch, _ = labelled_scenes(domain, scenes, feature_map=_feature_map(args))
    labelled = int((batch.labels >= 0).sum())
    if labelled == 0:
        raise KbrecError(f"{scenes}: none of its objects has a label; --calibrate-on needs labelled scenes")
    calibrate_on(model, domain, batch, group_by=args.group_by)
    strength = f"; {_strength(model)}" if _strength(model) else ""
    return (f"temperature {before:.2f} -> {model.temperature_:.2f}{strength}, refitted on {scenes}'s {labelled} "
            "labelled objects")


def _report_out(args: argparse.Namespace, report, command: str) -> int:
    """Print the report (text or JSON) and its notes, write the plots (a KbrecError when their folder cannot be
    written); the exit code."""
    _print_report(args, report, command)
    return EXIT_OK


def _print_report(args: argparse.Namespace, report, command: str) -> None:
    from kbrec.evaluation import write_plots

    for line in report.context.get("skipped", []):
        print(f"kbrec {command}: skipped {line}", file=sys.stderr)
    for line in report.context.get("feature_screens", []):
        print(f"kbrec {command}: {line}", file=sys.stderr)
    if args.plots:
        for path in write_plots(report, args.plots):
            print(f"kbrec {command}: wrote {path}", file=sys.stderr)
    if args.json:
        json.dump(report.to_dict(), sys.stdout, indent=2)
        print()
        return
    print(report.format())
    if report.context.get("scenes_with_edges"):
        print(f"belief propagation did not converge on {report.context['bp_unconverged_scenes']} of the "
              f"{report.context['scenes_with_edges']} scenes with context edges")
    for line in report.context.get("fold_training", []):
        print(f"  fold training: {line}")
    baselines = report.context.get("baselines")
    if baselines:
        print("on the same folds and features:")
        print(f"  {'kbrec CRF (this report)':<52} {100 * report.micro_recall:6.2f} %")
        for name, accuracy in baselines.items():
            print(f"  {name:<52} {100 * accuracy:6.2f} %")


def _cmd_eval(args: argparse.Namespace) -> int:
    from kbrec.evaluation import evaluate_model, load_label_map
    from kbrec.recognizers import load_model, train
    from kbrec.recognizers.model_file import read_model_metadata  # it names the ontology to load

    if args.group_by and not args.refine_on:
        print("kbrec eval: --group-by says which of --refine-on's scenes are held out together; give --refine-on "
              "DEV.jsonl too, or drop --group-by", file=sys.stderr)
        return EXIT_BAD_INPUT
    label_map = load_label_map(args.label_map) if args.label_map else None
    feature_map = _feature_map(args)
    if args.target.endswith(".npz"):
        meta = read_model_metadata(args.target)
        domain = domain_for(args, meta.get("ontology_iri"))
        model = load_model(args.target, domain=domain)
        context = {"evaluated": args.target, "protocol": "trained model"}
    else:
        from kbrec.domain import load_domain

        domain = load_domain(args.target)
        if args.refine_on:
            return _eval_refined(args, domain, label_map, feature_map)
        model, training, _ = train(domain, n_scenes=args.train_synthetic, random_state=args.seed,
                                   feature_set=args.features, representation=args.representation,
                                   **_crf_params(args))
        print(training.format(), file=sys.stderr)
        print(f"  {model.selection_.summary()}", file=sys.stderr)
        context = {"evaluated": f"CRF trained on {args.train_synthetic} synthetic scenes (seed {args.seed})",
                   "protocol": "train on the ontology, test on the file"}
    if args.refine_on:
        raise KbrecError("--refine-on refines an ontology before training; give an ontology, not a model file")
    report = evaluate_model(model, domain, args.scenes, label_map=label_map, skip_invalid=args.skip_invalid,
                            context=context, feature_map=feature_map)
    if report.n_objects == 0:
        print(f"kbrec eval: {args.scenes}: nothing to score: none of its objects has a label (kbrec recognize "
              "labels unlabelled scenes; kbrec eval needs the true labels)", file=sys.stderr)
        return EXIT_NEGATIVE
    return _report_out(args, report, "eval")


def _eval_refined(args: argparse.Namespace, domain, label_map, feature_map) -> int:
    """``kbrec eval ONTOLOGY --refine-on DEV --scenes TEST``: refine on DEV, synthesise, train, test on TEST; beside
    it the CRF trained on DEV's real objects, tested on the same file."""
    import tempfile

    from kbrec.evaluation import calibrate_on, evaluate_model, labelled_scenes, refine_and_train
    from kbrec.recognizers import train

    dev, _ = labelled_scenes(domain, args.refine_on, label_map=label_map, feature_map=feature_map)
    with tempfile.TemporaryDirectory(prefix="kbrec-eval-refine-") as tmp:
        model, refined = refine_and_train(domain, dev, tmp, n_synthetic=args.train_synthetic, random_state=args.seed,
                                          prior_weight=args.prior_weight, data_file=args.refine_on,
                                          feature_set=args.features, representation=args.representation,
                                          **_crf_params(args, calibrated=not args.synthetic_temperature))
        print(f"  refined on {args.refine_on}; synthetic training: {model.selection_.summary()}", file=sys.stderr)
        if not args.synthetic_temperature:
            calibrate_on(model, refined, dev, group_by=args.group_by)
            strength = f"{_strength(model)}, " if _strength(model) else ""
            print(f"  refitted on {args.refine_on}: {strength}temperature {model.temperature_:.2f}", file=sys.stderr)
        context = {"evaluated": f"CRF trained on {args.train_synthetic} synthetic scenes of the ontology refined on "
                                f"{args.refine_on} (seed {args.seed})", "protocol": "refine, synthesise, train, test on the file"}
        report = evaluate_model(model, refined, args.scenes, label_map=label_map, skip_invalid=args.skip_invalid,
                                context=context, feature_map=feature_map)
    real, _, _ = train(domain, scenes=args.refine_on, random_state=args.seed, feature_set=args.features,
                       representation=args.representation, feature_map=feature_map,
                       **(_crf_params(args) | {"cooccurrence": "learned"}))
    direct = evaluate_model(real, domain, args.scenes, label_map=label_map, skip_invalid=args.skip_invalid,
                            feature_map=feature_map)
    report.context["baselines"] = {f"kbrec CRF trained on {args.refine_on}'s real objects": round(direct.micro_recall, 6)}
    return _report_out(args, report, "eval")


def _cmd_cv(args: argparse.Namespace) -> int:
    from kbrec.evaluation import cross_validate, load_label_map
    from kbrec.scenes import read_header

    label_map = load_label_map(args.label_map) if args.label_map else None
    domain = domain_for(args, None if args.ontology else read_header(args.scenes).get("domain"))
    if args.refine:
        from kbrec.evaluation import cross_validate_refined

        report = cross_validate_refined(domain, args.scenes, folds=args.folds, group_by=args.group_by,
                                        n_synthetic=args.train_synthetic, random_state=args.seed,
                                        prior_weight=args.prior_weight, feature_set=args.features,
                                        label_map=label_map, skip_invalid=args.skip_invalid,
                                        feature_map=_feature_map(args), representation=args.representation,
                                        real_trained=not args.no_baselines, calibrate=not args.synthetic_temperature,
                                        **_crf_params(args, calibrated=not args.synthetic_temperature))
    else:
        report = cross_validate(domain, args.scenes, folds=args.folds, group_by=args.group_by,
                                feature_set=args.features, label_map=label_map, skip_invalid=args.skip_invalid,
                                random_state=args.seed, baselines=not args.no_baselines,
                                representation=args.representation, feature_map=_feature_map(args),
                                **_crf_params(args))
    return _report_out(args, report, "cv")


def _add_temperature_option(p: argparse.ArgumentParser, refine: str) -> None:
    p.add_argument("--synthetic-temperature", action="store_true",
                   help=f"with {refine}: keep the temperature fitted on held-out synthetic scenes (by default it is "
                        "refitted on the labelled scenes refinement uses, so that probabilities hold on real data)")


def _add_crf_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("the CRF")
    g.add_argument("--representation", choices=["ontology", "raw"], default="ontology",
                   help="'ontology' (default): log scales and each class's distance to its typical values; 'raw': the "
                        "features as computed, as published")
    g.add_argument("--training", choices=["staged", "joint"], default="staged",
                   help="'staged' (default): unary part, then pairwise part, each regularised on held-out scenes; "
                        "'joint': one pseudo-likelihood fit, as published")
    g.add_argument("--context", choices=["auto", "always", "none"], default="auto",
                   help="'auto' (default) keeps context only where it beats no context on held-out scenes")
    g.add_argument("--cooccurrence", choices=["auto", "learned", "stated"], default="auto",
                   help="where the CRF's co-occurrence bias comes from: 'learned' from the training scenes (as "
                        "published); 'stated' from the ontology's neighbour affinities (kbrec:neighbourAffinity, which "
                        "kbrec refine writes), at a strength refitted on labelled scenes; 'auto' (default): stated where "
                        "labelled scenes refit it (--refine, --refine-on, --calibrate-on with an ontology that states "
                        "affinities), learned otherwise")
    g.add_argument("--inference", choices=["bp", "icm", "exact"], default="bp", help="CRF MAP inference (default: bp)")
    g.add_argument("--tying", choices=["full", "symmetric", "diagonal"], default="full", help="CRF pairwise weight tying")


def add_learning_commands(sub: argparse._SubParsersAction) -> None:
    from kbrec.synth import MISSING_RATE

    p = sub.add_parser("train", help="train a recogniser (CRF by default) from an ontology or labelled scenes",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Train on N synthetic scenes sampled from the ontology (the published method: no real data),\n"
                                   "or on a labelled scene file. The features come from one of the ontology's feature sets. The\n"
                                   "model file is .npz arrays plus JSON metadata (no pickle) naming the ontology, classes and features.\n"
                                   "Synthetic training hides measured features (planarity, colour) at random, so that the model\n"
                                   "also recognises without them.",
                       epilog="examples:\n  kbrec train office -n 1500 --seed 0 -o office.npz\n"
                              "  kbrec train office --features '#1' -o office-unary.npz\n"
                              "  kbrec train office --representation raw --training joint -o published.npz\n"
                              "  kbrec train home --scenes labelled.jsonl --feature-map my-features.json -o home-real.npz\n"
                              "  kbrec train home-refined.owl -n 1500 --calibrate-on labelled.jsonl -o home-refined.npz\n"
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
    p.add_argument("--missing-rate", type=float, default=MISSING_RATE, metavar="R",
                   help=f"synthetic training: share of measured feature values hidden (default: {MISSING_RATE})")
    p.add_argument("--feature-map", metavar="FILE", help="with --scenes: JSON map of the file's feature names and scales "
                   "to the ontology's (see the README's Scene files)")
    p.add_argument("--views", type=int, default=2, help="points: camera views rendered per synthetic scene (default: 2)")
    p.add_argument("--local", metavar="POINTS.npz",
                   help="train the CRF to use this point recogniser's confidences (renders a confidence bank first)")
    p.add_argument("--bank-scenes", type=int, default=20, metavar="N",
                   help="with --local: synthetic scenes rendered (2 views each) for the confidence bank (default: 20)")
    p.add_argument("--calibrate-on", metavar="LABELLED.jsonl",
                   help="refit the CRF's temperature on these labelled real scenes (e.g. those the ontology was refined "
                        "on), so its probabilities hold on your sensor; never changes its predictions, except with "
                        "--cooccurrence stated, whose strength is refitted there too")
    p.add_argument("--group-by", metavar="KEY", help="with --calibrate-on and --cooccurrence stated: scene metadata field "
                   "(e.g. room) whose scenes are held out together while the strength is chosen")
    _add_crf_options(p)
    p.add_argument("-o", "--output", required=True, help="model file to write (.npz)")
    p.set_defaults(func=_cmd_train)

    eval_epilog = ("The JSON report holds micro and macro precision and recall, the F-measure (harmonic mean of the macro\n"
                   "values), per-class figures, the confusion matrix, the expected calibration error, objects rejected as\n"
                   "unknown, and what was evaluated (ontology, feature set, file).\n\n")
    p = sub.add_parser("eval", help="score a recogniser on a labelled scene file (text, JSON, PNG plots)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Evaluate a trained model (MODEL.npz) on labelled scenes, or train a CRF on synthetic scenes\n"
                                   "of an ontology first and then evaluate it (the published protocol: no real training data).\n"
                                   "A model trained on synthetic scenes first screens the file's measured features against the\n"
                                   "ontology and sets aside those the sensor defines differently (said on stderr).",
                       epilog=eval_epilog + "examples:\n  kbrec eval office.npz --scenes test.jsonl --plots report/\n"
                              "  kbrec eval home --train-synthetic 1500 --scenes objects.jsonl --json\n"
                              "  kbrec eval office.npz --scenes nyu.json --label-map nyu-to-office.json --skip-invalid\n"
                              "  kbrec eval home --refine-on dev.jsonl --train-synthetic 1500 --scenes test.jsonl")
    p.add_argument("target", metavar="MODEL|ONTOLOGY", help="a model file (.npz), or an ontology to train on first")
    p.add_argument("--scenes", required=True, metavar="FILE", help="labelled scene file to evaluate on")
    p.add_argument("--ontology", metavar="FILE", help="the model's ontology, when it is not a shipped domain")
    p.add_argument("--train-synthetic", type=int, default=1500, metavar="N", help="synthetic training scenes (default: 1500)")
    p.add_argument("--refine-on", metavar="DEV.jsonl", help="refine the ontology on these labelled scenes first (kbrec refine), "
                   "then synthesise and train; prints beside it the CRF trained on DEV's real objects")
    add_prior_weight_option(p, "with --refine-on: ")
    _add_temperature_option(p, "--refine-on")
    p.add_argument("--group-by", metavar="KEY", help="with --refine-on and --cooccurrence stated: scene metadata field "
                   "(e.g. room) whose scenes are held out together while the strength is chosen")
    p.add_argument("--seed", type=int, default=0, help="seed for the synthetic training scenes (default: 0)")
    p.add_argument("--features", metavar="SET", help="feature set when training from an ontology (default: the domain's)")
    p.add_argument("--label-map", metavar="FILE", help='JSON object mapping your labels to classes, null to leave unscored')
    p.add_argument("--feature-map", metavar="FILE", help="JSON map of the file's feature names and scales to the ontology's")
    p.add_argument("--skip-invalid", action="store_true", help="skip bad scenes (listed on stderr) instead of stopping")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--plots", metavar="DIR", help="write confusion.png and per_class.png into DIR")
    _add_crf_options(p)
    p.set_defaults(func=_cmd_eval)

    p = sub.add_parser("cv", help="cross-validate the CRF on labelled scenes (trained and tested on real data)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="K-fold cross-validation on a labelled scene file: train on the other folds, test on the\n"
                                   "held-out one, pool the predictions into one report. --group-by keeps scenes sharing a\n"
                                   "metadata value (a room, an office) in the same fold, and in the CRF's own validation\n"
                                   "folds. Beside the CRF it prints, on the same folds and features, its unary part alone,\n"
                                   "kbrec's local recogniser and scikit-learn's RandomForest.",
                       epilog=eval_epilog + "examples:\n"
                              "  kbrec cv --scenes ../shared/data/robot-at-home/objects-dev.jsonl --folds 5 --group-by room\n"
                              "  kbrec cv --scenes uma-offices.jsonl --folds 5 --group-by office --features '#1'\n"
                              "  kbrec cv --scenes ../shared/data/robot-at-home/objects-dev.jsonl --group-by room --refine")
    p.add_argument("--scenes", required=True, metavar="FILE", help="labelled scene file")
    p.add_argument("--folds", type=int, default=5, help="number of folds (default: 5)")
    p.add_argument("--group-by", metavar="KEY", help="scene metadata field whose scenes must share a fold")
    p.add_argument("--ontology", metavar="FILE", help="ontology (default: the shipped domain the file's header names)")
    p.add_argument("--features", metavar="SET", help="feature set (default: the domain's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the CRF's validation folds (default: 0)")
    p.add_argument("--no-baselines", action="store_true", help="skip the no-context baselines (twice as fast)")
    p.add_argument("--refine", action="store_true", help="the published comparison: in each fold refine the ontology on "
                   "the training folds, train on its synthetic scenes only, test on the held-out fold; beside it the "
                   "CRF trained on the same folds' real objects")
    p.add_argument("--train-synthetic", type=int, default=1500, metavar="N", help="with --refine: synthetic training "
                   "scenes per fold (default: 1500)")
    add_prior_weight_option(p, "with --refine: ")
    _add_temperature_option(p, "--refine")
    p.add_argument("--label-map", metavar="FILE", help="JSON object mapping your labels to classes")
    p.add_argument("--feature-map", metavar="FILE", help="JSON map of the file's feature names and scales to the ontology's")
    p.add_argument("--skip-invalid", action="store_true", help="skip bad scenes instead of stopping")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--plots", metavar="DIR", help="write confusion.png and per_class.png into DIR")
    _add_crf_options(p)
    p.set_defaults(func=_cmd_cv)
