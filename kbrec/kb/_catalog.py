"""Read Protégé's ``catalog-v001.xml`` (OASIS XML catalog) so imports resolve to local files, never the network."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from urllib.parse import urlparse
from urllib.request import url2pathname

from kbrec._errors import OntologyLoadError

__all__ = ["CATALOG_NAME", "read_catalog"]

CATALOG_NAME = "catalog-v001.xml"
_NS = "{urn:oasis:names:tc:entity:xmlns:xml:catalog}"


def read_catalog(folder: Path) -> dict[str, Path]:
    """Map each IRI named in ``folder/catalog-v001.xml`` to its local file; empty when there is no catalog."""
    path = folder / CATALOG_NAME
    if not path.is_file():
        return {}
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise OntologyLoadError(str(path), f"the catalog is not well-formed XML ({exc}); fix it or let Protégé rewrite it") from None
    mapping: dict[str, Path] = {}
    for element in root.iter(f"{_NS}uri"):
        name, uri = element.get("name"), element.get("uri")
        if name and uri:
            target = Path(url2pathname(urlparse(uri).path)) if uri.startswith("file:") else Path(uri)
            mapping[name] = target if target.is_absolute() else (folder / target).resolve()
    return mapping
