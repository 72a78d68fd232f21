"""Where the ontologies, SHACL shapes and SPARQL queries that ship with kbrec live."""

from __future__ import annotations

from pathlib import Path

__all__ = ["ontologies_dir", "shapes_dir", "queries_dir", "shipped_ontology", "SHIPPED_DOMAINS"]

_PACKAGE = Path(__file__).resolve().parent
SHIPPED_DOMAINS = ("office", "home", "tabletop")


def _data_dir(name: str) -> Path:
    # A wheel carries the folders inside the package; a source checkout keeps them at the top level.
    packaged = _PACKAGE / "_data" / name
    return packaged if packaged.is_dir() else _PACKAGE.parent / name


def ontologies_dir() -> Path:
    """Folder of the shipped ontologies and their ``catalog-v001.xml``."""
    return _data_dir("ontologies")


def shapes_dir() -> Path:
    """Folder of the shipped SHACL shapes."""
    return _data_dir("shapes")


def queries_dir() -> Path:
    """Folder of the SPARQL queries (``*.rq``) from which the domain model is derived."""
    return _PACKAGE / "queries"


def shipped_ontology(name_or_path: str | Path) -> Path:
    """Resolve a shipped domain name (``office``, ``home``, ``tabletop``, ``core``) or return the path unchanged."""
    text = str(name_or_path)
    if text in SHIPPED_DOMAINS or text == "core":
        return ontologies_dir() / f"{text}.owl"
    return Path(name_or_path)
