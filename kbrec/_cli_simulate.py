"""``kbrec simulate``: the waiter-robot simulation and the published ablation (registered by :mod:`kbrec.cli`)."""

from __future__ import annotations

import argparse
import json
import sys
import warnings

from kbrec._cli_store import add_store_options, open_cli_store
from kbrec._cli_common import EXIT_OK
from kbrec._errors import KbrecError

__all__ = ["add_simulate_command"]


def _cmd_simulate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from kbrec.domain import load_domain
    from kbrec.simulation import plot_frame, simulate_waiter, train_waiter_models

    domain = load_domain(args.ontology)
    store = open_cli_store("simulate", args.store, timeout=args.timeout) if args.store else None  # before the work
    if domain.support_class is None:
        raise KbrecError(f"{args.ontology}: the waiter simulation needs a domain with a support class (a table), "
                         "like the shipped tabletop domain")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        models = train_waiter_models(domain, local_scenes=args.local_scenes, bank_scenes=args.bank_scenes,
                                     crf_scenes=args.crf_scenes, random_state=args.seed,
                                     progress=lambda text: print(f"kbrec simulate: {text}", file=sys.stderr))
        with tqdm(total=args.tables * args.stops, desc="simulating the waiter robot", unit="frame", disable=None,
                  file=sys.stderr) as bar:
            report = simulate_waiter(domain, models, tables=args.tables, stops=args.stops, random_state=args.seed + 1,
                                     plot_at=(0, min(4, args.stops - 1)), progress=bar.update)
    if store is not None and report.plot_frame is not None:
        from kbrec.writeback import WriteContext

        written = store.write(report.plot_frame["anchors"], domain, WriteContext(robot="waiter"),
                              support=report.plot_frame["support"], verify=args.verify)
        store.add_ontology(domain)  # the shipped questions read their rules (defined classes) from it
        print(f"kbrec simulate: wrote {written.anchors} anchors of the pictured table into {args.store} "
              f"(graph {written.graph})", file=sys.stderr)
    if args.plot and report.plot_frame is not None:
        plot_frame(report.plot_frame, args.plot)
        print(f"kbrec simulate: wrote {args.plot}", file=sys.stderr)
    if args.json:
        json.dump(report.to_dict(), sys.stdout, indent=2)
        print()
    else:
        print(report.format())
    return EXIT_OK


def add_simulate_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="the simulated waiter robot: online recognition with anchoring, and the published ablation",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Train everything from the ontology alone (the local point recogniser on rendered frames, the\n"
                                   "anchoring matcher and two CRFs on synthetic scenes), then drive a robot around held-out synthetic\n"
                                   "restaurant tables: each stop renders a partial view, segments it, gets local confidences and feeds\n"
                                   "world models configured as in the published Table I (Loc, CRF+A, CRF+Loc, CRF+A+Loc). Prints the\n"
                                   "accuracy table for small objects (fork, knife, spoon), other objects and in total, and how well\n"
                                   "anchoring associated detections.",
                       epilog="examples:\n  kbrec simulate                        the default run (about 3 minutes on 2 cores)\n"
                              "  kbrec simulate --tables 20 --plot frame.png --json > ablation.json")
    p.add_argument("ontology", nargs="?", default="tabletop", metavar="ONTOLOGY", help="a domain with a support class (default: tabletop)")
    p.add_argument("--tables", type=int, default=12, help="held-out tables the robot visits (default: 12)")
    p.add_argument("--stops", type=int, default=8, help="stops (frames) around each table (default: 8)")
    p.add_argument("--local-scenes", type=int, default=60, help="synthetic scenes rendered (2 views each) to train the point recogniser (default: 60)")
    p.add_argument("--bank-scenes", type=int, default=20, help="further scenes rendered for the recogniser's observation bank (default: 20)")
    p.add_argument("--crf-scenes", type=int, default=1500, help="synthetic scenes the CRFs train on (default: 1500)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.add_argument("--plot", metavar="PNG", help="write a top-down picture of one frame (anchors in/out of view, context edges)")
    add_store_options(p, verify=True, help="write the pictured table's anchors into this on-disk store or SPARQL "
                      "server (then: kbrec query)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_cmd_simulate)
