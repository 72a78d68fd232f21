"""``kbrec query`` and ``kbrec reason``: SPARQL over the world store, and a reasoner's entailments written into it
(registered by :mod:`kbrec.cli`)."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from kbrec._errors import KbrecError

__all__ = ["add_query_command", "add_reason_command"]


def _existing_store(spec: str | None):
    from kbrec.writeback import open_store

    if spec is None or not (spec.startswith(("http://", "https://")) or Path(spec).exists()):
        raise KbrecError(f"{spec}: no store there; write one first (kbrec simulate --store DIR) or give its "
                         "directory or a SPARQL server URL")
    return open_store(spec)


def _cmd_query(args: argparse.Namespace) -> int:
    try:
        text = Path(args.query).read_text(encoding="utf-8") if args.query.endswith(".rq") else args.query
        bindings = {}
        for item in args.bind or []:
            name, sep, value = item.partition("=")
            if not sep:
                raise KbrecError(f"--bind {item!r}: write NAME=VALUE (an IRI or a plain value)")
            bindings[name] = value
        rows = _existing_store(args.store).query(text, **bindings)
    except OSError as exc:
        print(f"kbrec query: {exc}", file=sys.stderr)
        return 2
    except KbrecError as exc:
        print(f"kbrec query: {exc}", file=sys.stderr)
        return 2
    names = list(rows[0]) if rows else []
    if args.format == "json":
        json.dump(rows, sys.stdout, indent=1)
        print()
    elif args.format == "csv":
        writer = csv.DictWriter(sys.stdout, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)
    else:
        widths = {n: max(len(n), *(len(str(r[n])) for r in rows)) for n in names}
        print("  ".join(n.ljust(widths[n]) for n in names))
        for r in rows:
            print("  ".join(str(r[n]).ljust(widths[n]) for n in names))
        print(f"({len(rows)} rows)", file=sys.stderr)
    return 0


def add_query_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("query", help="run a SPARQL SELECT or ASK over a world store (the recognised objects)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Query the recognised world: every robot's named graph together (their union). Values given\n"
                                   "with --bind are bound as SPARQL values (IRIs or literals), never pasted into the query.",
                       epilog="examples:\n"
                              "  kbrec query --store world/ 'PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#>\n"
                              "      SELECT ?a ?p WHERE { ?a a ?cls ; kbrec:recognitionProbability ?p }' \\\n"
                              "      --bind cls=https://w3id.org/kbrec/ontologies/tabletop#Mug\n"
                              "  kbrec query --store world/ queries/incomplete-settings.rq --format json")
    p.add_argument("query", metavar="QUERY|FILE.rq", help="SPARQL text, or a .rq file")
    p.add_argument("--store", metavar="DIR|URL", help="the on-disk store (a directory), or a SPARQL 1.1 server's URL "
                   "(credentials from KBREC_STORE_USER / KBREC_STORE_PASSWORD)")
    p.add_argument("--bind", action="append", metavar="NAME=VALUE", help="bind ?NAME to VALUE (repeatable)")
    p.add_argument("--format", choices=["table", "json", "csv"], default="table", help="output format (default: table)")
    p.set_defaults(func=_cmd_query)


def _cmd_reason(args: argparse.Namespace) -> int:
    from kbrec import load_domain
    from kbrec.writeback import WriteContext, write_inferences

    try:
        domain = load_domain(args.ontology)
        context = WriteContext(world=args.world, robot=args.robot)
        report = write_inferences(_existing_store(args.store), domain, context, reasoner=args.reasoner)
    except (KbrecError, ValueError) as exc:
        print(f"kbrec reason: {exc}", file=sys.stderr)
        return 2
    print(report.summary())
    if report.result.note:
        print(f"  ({report.result.note})")
    return 0 if report.result.consistent and not report.overtaken else 1


def add_reason_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reason", help="reason over a robot's written-back world and write the entailments next to it",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Run the OWL reasoner over the domain ontology and one robot's world in the store, and write\n"
                                   "what it entails about the anchors into the named graph <world>/graph/<robot>/inferred:\n"
                                   "their inferred classes (a complete place setting, every superclass) and the relations\n"
                                   "that follow from the property axioms (isNearTo both ways, isUnder from isOn,\n"
                                   "kbrec:spatialRelation). Queries see them at once. The robot's next write drops them,\n"
                                   "so they never describe an older world; reason again after it.\n"
                                   "Exit code 1 when the world is inconsistent with the ontology (nothing is written then).",
                       epilog="examples:\n"
                              "  kbrec simulate --store world/          # writes the robot 'waiter'\n"
                              "  kbrec reason tabletop --store world/ --robot waiter\n"
                              "  kbrec query --store world/ 'PREFIX t: <https://w3id.org/kbrec/ontologies/tabletop#>\n"
                              "      SELECT ?plate WHERE { ?plate a t:CompletePlaceSetting }'\n"
                              "  kbrec reason my_domain.owl --store http://localhost:7878 --world cafe --robot waiter2")
    p.add_argument("ontology", metavar="ONTOLOGY", help="the domain the world was recognised in: a shipped name "
                   "(tabletop, office, home) or an ontology file")
    p.add_argument("--store", metavar="DIR|URL", help="the on-disk store (a directory), or a SPARQL 1.1 server's URL")
    p.add_argument("--world", default="default", help="the world's name, as written (default: default)")
    p.add_argument("--robot", default="robot", help="the robot whose world to reason over (default: robot)")
    p.add_argument("--reasoner", choices=["auto", "hermit", "owlrl"], default="auto",
                   help="'auto' (HermiT when Java is found, else owlrl, and it says so), 'hermit' or 'owlrl'")
    p.set_defaults(func=_cmd_reason)
