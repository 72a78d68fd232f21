"""``kbrec query`` and ``kbrec reason``: SPARQL over the world store, and a reasoner's entailments written into it
(registered by :mod:`kbrec.cli`)."""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from pathlib import Path

from kbrec._cli_store import add_store_options, open_cli_store
from kbrec._cli_common import EXIT_BAD_INPUT, EXIT_NEGATIVE, EXIT_OK
from kbrec._errors import KbrecError

__all__ = ["add_query_command", "add_reason_command"]


_UPDATE = re.compile(r"\s*+(?:(?>PREFIX\s+[^\s:]*:\s*<[^>]*>|BASE\s*<[^>]*>|#[^\n]*+)\s*+)*+"
                     r"(INSERT|DELETE|LOAD|CLEAR|CREATE|DROP|COPY|MOVE|ADD|WITH)\b", re.IGNORECASE)
"""An update's first keyword after the prologue (PREFIX, BASE, comments), matched without backtracking into a
comment (so '# plates with a fork' is not WITH)."""


def _query_text(args: argparse.Namespace) -> str:
    text = Path(args.query).read_text(encoding="utf-8") if args.query.endswith(".rq") else args.query
    if m := _UPDATE.match(text):
        raise KbrecError(f"this is a SPARQL update ({m.group(1).upper()} ...), and kbrec query only reads (SELECT or "
                         "ASK); the store was not touched. kbrec writes through recognize, simulate and reason; to "
                         "change a shared store by hand, send the update to the server's /update endpoint")
    return text


def _bindings(text: str, items: list[str]) -> dict[str, str]:
    bindings: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep:
            raise KbrecError(f"--bind {item!r}: write NAME=VALUE (an IRI or a plain value)")
        if name in bindings:
            raise KbrecError(f"--bind {name}: given twice ({bindings[name]!r} and {value!r}); give each name once")
        if not re.search(rf"[?$]{re.escape(name)}\b", text):
            found = sorted(set(re.findall(r"[?$](\w+)", text)))
            raise KbrecError(f"--bind {name}: the query has no variable ?{name} (it has "
                             f"{', '.join('?' + f for f in found) or 'none'})")
        bindings[name] = value
    return bindings


def _cmd_query(args: argparse.Namespace) -> int:
    try:
        text = _query_text(args)
        bindings = _bindings(text, args.bind or [])
        store = open_cli_store("query", args.store, read_only=True, timeout=args.timeout, must_exist=True)
        rows = store.query(text, **bindings)
    except (OSError, KbrecError) as exc:
        print(f"kbrec query: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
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
    return EXIT_OK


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
    add_store_options(p, help="the on-disk store (a directory, opened read-only), or a SPARQL 1.1 server's URL "
                      "(credentials from KBREC_STORE_USER / KBREC_STORE_PASSWORD)")
    p.add_argument("--bind", action="append", metavar="NAME=VALUE", help="bind ?NAME to VALUE (repeatable)")
    p.add_argument("--format", choices=["table", "json", "csv"], default="table", help="output format (default: table)")
    p.set_defaults(func=_cmd_query)


def _cmd_reason(args: argparse.Namespace) -> int:
    from kbrec import load_domain
    from kbrec.writeback import WriteContext, write_inferences

    domain = load_domain(args.ontology)
    context = WriteContext(world=args.world, robot=args.robot)
    store = open_cli_store("reason", args.store, timeout=args.timeout, must_exist=True)
    report = write_inferences(store, domain, context, reasoner=args.reasoner)
    print(report.summary())
    if report.result.note:
        print(f"  ({report.result.note})")
    return EXIT_OK if report.result.consistent and not report.overtaken else EXIT_NEGATIVE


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
    add_store_options(p)
    p.add_argument("--world", default="default", help="the world's name, as written (default: default)")
    p.add_argument("--robot", default="robot", help="the robot whose world to reason over (default: robot)")
    p.add_argument("--reasoner", choices=["auto", "hermit", "owlrl"], default="auto",
                   help="'auto' (HermiT when Java is found, else owlrl, and it says so), 'hermit' or 'owlrl'")
    p.set_defaults(func=_cmd_reason)
