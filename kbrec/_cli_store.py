"""``kbrec store check`` / ``kbrec store recover``, and the store options every command that takes ``--store``
shares (registered by :mod:`kbrec.cli`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from kbrec._cli_common import EXIT_BAD_INPUT, EXIT_NEGATIVE, EXIT_OK
from kbrec._errors import KbrecError

__all__ = ["add_store_command", "add_store_options", "open_cli_store"]

_STORE_HELP = ("the on-disk store (a directory), or a SPARQL 1.1 server's URL (credentials from KBREC_STORE_USER / "
               "KBREC_STORE_PASSWORD)")


def add_store_options(p: argparse.ArgumentParser, *, required: bool = False, verify: bool = False,
                      help: str = _STORE_HELP) -> None:
    """``--store`` and ``--timeout`` (and ``--verify`` for commands that write)."""
    p.add_argument("--store", metavar="DIR|URL", required=required, help=help)
    p.add_argument("--timeout", type=float, metavar="SECONDS",
                   help="for a server: seconds one request may take in all, connecting included (default 60)")
    if verify:
        p.add_argument("--verify", action="store_true",
                       help="read the written anchors back and count them (for a server that may answer success "
                            "without storing, e.g. behind a proxy's login page)")


def open_cli_store(command: str, spec: str | None, *, read_only: bool = False, timeout: float | None = None,
                   must_exist: bool = False):
    """The store a command's ``--store`` names; what opening it found goes to stderr (a torn transaction)."""
    from kbrec.writeback import open_store

    remote = spec is not None and spec.startswith(("http://", "https://"))
    if spec is None or (must_exist and not remote and not Path(spec).exists()):
        raise KbrecError(f"{spec}: no store there; write one first (kbrec simulate --store DIR) or give its "
                         "directory or a SPARQL server URL")
    store = open_store(spec, read_only=read_only, timeout=timeout)
    for note in getattr(store, "notes", ()):
        print(f"kbrec {command}: note: {note}", file=sys.stderr)
    return store


def _cmd_check(args: argparse.Namespace) -> int:
    from kbrec.writeback import check_store

    try:
        report = check_store(args.folder)
    except KbrecError as exc:
        print(f"kbrec store check: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(report.summary())
    return EXIT_OK if report.ok else EXIT_NEGATIVE


def _cmd_recover(args: argparse.Namespace) -> int:
    from kbrec.writeback import recover_store

    try:
        report = recover_store(args.folder, args.to)
    except (KbrecError, OSError) as exc:
        print(f"kbrec store recover: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(report.summary())
    print(f"  check it with 'kbrec store check {args.to}', then move it in place of {args.folder} (keep the "
          "damaged folder until you are sure)", file=sys.stderr)
    return EXIT_OK


def add_store_command(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("store", help="check an on-disk store folder, or recover what a damaged one holds",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="An on-disk store folder keeps a snapshot and a journal of every write since, each\n"
                                   "record checksummed and fsync'ed. What it promises:\n"
                                   "  * a crash (kill -9, power loss) loses at most the write in progress: the torn\n"
                                   "    last record is ignored on open, and cut off by the next write;\n"
                                   "  * a damaged byte anywhere else (a record or snapshot whose checksum fails) is an\n"
                                   "    error that names the file, the record and its offset; no file is changed;\n"
                                   "  * 'check' reads the folder (never changing it) and says what is intact, per\n"
                                   "    named graph; 'recover' copies the world as of the last intact record into a\n"
                                   "    new folder (the damaged record and every later one are left out).\n"
                                   "Exit codes: check 0 intact, 1 damaged, 2 no store folder; recover 0 done, 2 failed.",
                       epilog="examples:\n"
                              "  kbrec store check world/\n"
                              "  kbrec store recover world/ --to world-recovered/\n"
                              "  kbrec store check world-recovered/ && mv world world-damaged && mv world-recovered world")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    c = actions.add_parser("check", help="say what a store folder holds and whether it is intact (reads only)")
    c.add_argument("folder", metavar="DIR", help="the store folder")
    c.set_defaults(func=_cmd_check)
    r = actions.add_parser("recover", help="copy a damaged store's world as of its last intact record into a new folder")
    r.add_argument("folder", metavar="DIR", help="the damaged store folder (only read)")
    r.add_argument("--to", required=True, metavar="NEW_DIR", help="a folder that does not exist yet")
    r.set_defaults(func=_cmd_recover)
