"""``kbrec refine``: fit an ontology's typical values, relation frequencies, occurrences and neighbour affinities to
labelled scenes, into a separate, reviewable ontology file with provenance (registered by :mod:`kbrec.cli`)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from kbrec._cli_common import EXIT_BAD_INPUT, EXIT_OK
from kbrec._errors import KbrecError

__all__ = ["add_prior_weight_option", "add_refine_command"]


def _cmd_refine(args: argparse.Namespace) -> int:
    from kbrec.domain import load_domain, local_name
    from kbrec.evaluation import labelled_scenes, load_label_map
    from kbrec.kb import CATALOG_NAME
    from kbrec.refinement import estimate_refinement, write_refined, write_report
    from kbrec.scenes import load_feature_map

    start = time.perf_counter()
    domain = load_domain(args.ontology)
    label_map = load_label_map(args.label_map) if args.label_map else None
    feature_map = load_feature_map(args.feature_map) if args.feature_map else None
    batch, read = labelled_scenes(domain, args.scenes, label_map=label_map, skip_invalid=args.skip_invalid,
                                  feature_map=feature_map)
    if not (batch.labels >= 0).any():
        raise KbrecError(f"{args.scenes}: none of its {batch.n_nodes} objects has a label of domain {domain.name}; "
                         "refinement needs labelled objects (map your labels with --label-map)")
    refinement = estimate_refinement(domain, batch, prior_weight=args.prior_weight)
    catalog = Path(args.output).parent / CATALOG_NAME
    before = catalog.read_bytes() if catalog.is_file() else None
    path = write_refined(refinement, args.output, data_file=args.scenes)
    for line in read.skipped:
        print(f"kbrec refine: skipped {line}", file=sys.stderr)
    seconds = time.perf_counter() - start
    print(f"refined {domain.name} on {refinement.n_objects} labelled objects in {refinement.n_scenes} scenes "
          f"({seconds:.2f} s): {len(refinement.values)} typical values, {len(refinement.relations)} relations, "
          f"{len(refinement.occurrences)} occurrences re-estimated, {len(refinement.correlations)} value correlations "
          f"and {len(refinement.affinities)} neighbour affinities written")
    print("largest changes (in the old deviations):")
    for c in refinement.largest(10):
        deviation = f"x/ {c.exact_gsd:.3g}" if c.exact_gsd is not None else f"± {c.std:.3g}"
        print(f"  {c.class_name:<14} {c.property_name:<22} {c.old.mean:>9.4g} -> {c.mean:<9.4g} {deviation:<10} "
              f"({local_name(c.variability)}{', exact' if c.exact_std is not None or c.exact_gsd is not None else ''}; "
              f"{c.n} samples; moved {c.shift:.1f})")
    strongest = sorted(refinement.correlations, key=lambda c: -abs(c.coefficient))[:3]
    if strongest:
        print("values that vary together, strongest (drawn jointly in synthetic scenes): " + "; ".join(
            f"{c.class_name} {local_name(c.first_iri)} & {local_name(c.second_iri)} {c.coefficient:+.2f}" for c in strongest))
    together = sorted((a for a in refinement.affinities if a.affinity > 0), key=lambda a: -a.affinity)[:4]
    if together:
        print("classes that stand together, most often against chance (kbrec:neighbourAffinity, for a CRF trained with "
              "--cooccurrence stated): " + "; ".join(f"{a.first_name}-{a.second_name} x{a.ratio:.1f} ({a.observed:g} edges)"
                                                      for a in together))
    print(f"wrote {path} (validate it: kbrec validate {path}; review it in Protégé)")
    if catalog.is_file() and catalog.read_bytes() != before:
        print(f"{'wrote' if before is None else 'added the imports to'} {catalog}, which resolves its imports offline "
              "(for kbrec and Protégé)")
    if args.report:
        try:
            written = write_report(refinement, args.report, plots=not args.no_plots)
        except KbrecError as exc:
            print(f"kbrec refine: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        plots = [p.name for p in written[2:]]
        affinities = " and the neighbour affinities' map (affinities.png)" if "affinities.png" in plots else ""
        print(f"wrote the report: {written[0].parent}/refinement.md, refinement.json, "
              f"{len([p for p in plots if p != 'affinities.png'])} class plots{affinities}")
    return EXIT_OK


def add_prior_weight_option(p: argparse.ArgumentParser, when: str = "") -> None:
    """``--prior-weight``, for ``kbrec refine`` and the commands that refine before training."""
    from kbrec.refinement import DEFAULT_PRIOR_WEIGHT

    p.add_argument("--prior-weight", type=float, default=DEFAULT_PRIOR_WEIGHT, metavar="W",
                   help=f"{when}labelled samples a knowledge-elicited value counts as (default: {DEFAULT_PRIOR_WEIGHT:g})")


def add_refine_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("refine", help="fit an ontology's typical values to labelled scenes (a new, reviewable file)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Re-estimate, from labelled scenes, each class's typical values and their deviations\n"
                                   "(median and interquartile range, on a log scale for log-scale properties), how often each relation holds\n"
                                   "(by the generator's own geometric tests), and how often each class occurs and repeats.\n"
                                   "Each estimate is pooled with the ontology's value, which counts as --prior-weight samples:\n"
                                   "4 labelled objects move a value a little, 300 nearly all the way. Measured features keep\n"
                                   "the sensor's definition. Classes and properties the data does not show keep their values.\n"
                                   "Each refined value also gets its distribution as quantiles (kbrec:quantiles), and values of a\n"
                                   "class that vary together a rank correlation (kbrec:valueCorrelation): synthetic scenes draw\n"
                                   "from those, jointly, so skewed, two-moded and correlated classes come out as the data showed.\n"
                                   "Which classes stand next to which is written as each pair's neighbour affinity\n"
                                   "(kbrec:neighbourAffinity: the log ratio of the context edges joining them to those chance\n"
                                   "would give); a CRF trained with --cooccurrence stated takes these as its co-occurrence bias.\n\n"
                                   "The output is the original ontology (same IRIs and imports, RDF/XML, a catalog beside it)\n"
                                   "with the refined values; every changed axiom is annotated with its sample count and its\n"
                                   "previous value, an exact kbrec:standardDeviation (or kbrec:geometricStandardDeviation)\n"
                                   "where the qualitative variability is too coarse, and the header says what it was derived\n"
                                   "from (prov:wasDerivedFrom). The shipped ontologies are never changed.",
                       epilog="examples:\n"
                              "  kbrec refine home --scenes ../shared/data/robot-at-home/objects-dev.jsonl -o home-refined.owl\n"
                              "  kbrec refine home --scenes labelled.jsonl -o home-refined.owl --report refine-report/\n"
                              "  kbrec validate home-refined.owl && kbrec train home-refined.owl -o home-refined.npz\n"
                              "  kbrec cv --scenes labelled.jsonl --group-by room --refine   (the published comparison)")
    p.add_argument("ontology", metavar="ONTOLOGY", help="ontology file or shipped domain name to refine")
    p.add_argument("--scenes", required=True, metavar="FILE", help="labelled scene file (JSON Lines, see Scene files)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.owl", help="refined ontology to write (never the input)")
    p.add_argument("--report", metavar="DIR", help="write refinement.md, refinement.json and a PNG per class into DIR")
    p.add_argument("--no-plots", action="store_true", help="with --report: only the tables")
    add_prior_weight_option(p)
    p.add_argument("--label-map", metavar="FILE", help="JSON object mapping your labels to classes, null to leave out")
    p.add_argument("--feature-map", metavar="FILE", help="JSON map of the file's feature names and scales to the ontology's")
    p.add_argument("--skip-invalid", action="store_true", help="skip bad scenes (listed on stderr) instead of stopping")
    p.set_defaults(func=_cmd_refine)
