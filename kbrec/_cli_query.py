"""``kbrec query``: SPARQL over the world store (registered by :mod:`kbrec.cli`)."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from kbrec._errors import KbrecError

__all__ = ["add_query_command"]


def _cmd_query(args: argparse.Namespace) -> int:
    from kbrec.writeback import open_store

    try:
        text = Path(args.query).read_text(encoding="utf-8") if args.query.endswith(".rq") else args.query
        bindings = {}
        for item in args.bind or []:
            name, sep, value = item.partition("=")
            if not sep:
                raise KbrecError(f"--bind {item!r}: write NAME=VALUE (an IRI or a plain value)")
            bindings[name] = value
        if args.store is None or not (args.store.startswith(("http://", "https://")) or Path(args.store).exists()):
            raise KbrecError(f"{args.store}: no store there; write one first (kbrec simulate --store DIR) or give its "
                             "directory or a SPARQL server URL")
        rows = open_store(args.store).query(text, **bindings)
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
