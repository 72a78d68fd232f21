"""A shared store: any SPARQL 1.1 Query/Update Protocol server given by URL (tested against the ``oxigraph`` server
on loopback; Fuseki and GraphDB speak the same protocol). A write is one update request, so the server applies it
as one transaction; transient failures are retried with exponential backoff."""

from __future__ import annotations

import json
import os
import time
import urllib.error
import urllib.parse
import urllib.request
from base64 import b64encode
from pathlib import Path
from typing import Any

from rdflib import Graph

from kbrec._errors import KbrecError
from kbrec.writeback._store import StoreBackend

__all__ = ["SparqlStore", "StoreUnavailableError", "config_path", "oxigraph_executable", "store_credentials"]


def oxigraph_executable() -> str | None:
    """The ``oxigraph`` server installed with this Python (its scripts folder), else on the PATH, else None."""
    import shutil
    import sys

    beside = Path(sys.executable).parent / "oxigraph"
    return str(beside) if beside.exists() else shutil.which("oxigraph")

_TRANSIENT = {408, 429, 500, 502, 503, 504}


def config_path() -> Path:
    """``$KBREC_STORE_CONFIG``, else ``$XDG_CONFIG_HOME/kbrec/stores.toml`` (``~/.config/kbrec/stores.toml``)."""
    if os.environ.get("KBREC_STORE_CONFIG"):
        return Path(os.environ["KBREC_STORE_CONFIG"])
    return Path(os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config") / "kbrec" / "stores.toml"


def store_credentials(url: str) -> tuple[str, str] | None:
    """(user, password) for a server: ``KBREC_STORE_USER`` / ``KBREC_STORE_PASSWORD`` when set, else the config
    file's table for the URL (``["http://host:7878"]`` with ``user`` and ``password``), else None.

    The config file must be readable by its owner only (``chmod 600``), like an SSH key.
    """
    import tomllib

    if os.environ.get("KBREC_STORE_USER"):
        return os.environ["KBREC_STORE_USER"], os.environ.get("KBREC_STORE_PASSWORD", "")
    path = config_path()
    if not path.exists():
        return None
    if path.stat().st_mode & 0o077:
        raise KbrecError(f"{path}: holds store passwords but others may read it; run chmod 600 {path}")
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8")).get(url.rstrip("/"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise KbrecError(f"{path}: is not valid TOML ({exc}); see the README's shared-store section") from None
    if table is None:
        return None
    if not isinstance(table, dict) or not isinstance(table.get("user"), str) or not isinstance(table.get("password"), str):
        raise KbrecError(f"{path}: the table for {url} needs user = \"...\" and password = \"...\" (strings)")
    return table["user"], table["password"]


class StoreUnavailableError(KbrecError, ConnectionError):
    """The SPARQL server could not be reached, or kept failing, after the retries."""


class SparqlStore(StoreBackend):
    """A SPARQL 1.1 Protocol server.

    Parameters
    ----------
    url : str
        The server's base URL (``http://127.0.0.1:7878``); queries go to ``<url>/query``, updates to
        ``<url>/update`` unless ``query_url`` / ``update_url`` say otherwise.
    retries : int, default=4
        Further attempts after a transient failure (connection refused or reset, 5xx, 429), waiting
        ``backoff`` × 2^attempt seconds in between.
    timeout : float, default=30.0
    credentials : tuple of (user, password), optional
        HTTP basic authentication. By default from :func:`store_credentials` (the environment, then the config
        file), never from the command line; never printed or logged.
    """

    def __init__(self, url: str, *, query_url: str | None = None, update_url: str | None = None, retries: int = 4,
                 backoff: float = 0.2, timeout: float = 30.0, credentials: tuple[str, str] | None = None) -> None:
        parsed = urllib.parse.urlparse(url)
        if parsed.scheme not in ("http", "https") or not parsed.netloc:
            raise KbrecError(f"{url!r} is not a SPARQL server URL; give one like http://127.0.0.1:7878")
        base = url.rstrip("/")
        self.url = base
        self.query_url = query_url or f"{base}/query"
        self.update_url = update_url or f"{base}/update"
        self.retries, self.backoff, self.timeout = retries, backoff, timeout
        if parsed.username or parsed.password:
            raise KbrecError(f"{parsed.scheme}://{parsed.hostname}: the URL carries credentials, which would stay in the "
                             "shell history; put them in KBREC_STORE_USER / KBREC_STORE_PASSWORD or the config file")
        if credentials is None:
            credentials = store_credentials(base)
        self._auth = None if credentials is None else "Basic " + b64encode(":".join(credentials).encode()).decode()

    def __repr__(self) -> str:  # never shows the credentials
        return f"SparqlStore({self.url!r})"

    def _request(self, url: str, body: bytes, content_type: str, accept: str) -> bytes:
        headers = {"Content-Type": content_type, "Accept": accept}
        if self._auth:
            headers["Authorization"] = self._auth
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            request = urllib.request.Request(url, data=body, headers=headers, method="POST")
            try:
                with urllib.request.urlopen(request, timeout=self.timeout) as response:
                    return response.read()
            except urllib.error.HTTPError as exc:
                detail = exc.read().decode("utf-8", "replace")[:500]
                if exc.code not in _TRANSIENT:
                    if exc.code == 400:
                        raise KbrecError(f"{self.url}: the server refused the request: {detail}") from None
                    raise StoreUnavailableError(f"{self.url}: HTTP {exc.code} {exc.reason}: {detail}") from None
                last = exc
            except (urllib.error.URLError, ConnectionError, TimeoutError) as exc:
                last = exc
            if attempt < self.retries:
                time.sleep(self.backoff * 2**attempt)
        reason = getattr(last, "reason", last)
        raise StoreUnavailableError(f"{self.url}: the SPARQL server is unreachable ({reason}) after {self.retries + 1} "
                                    "attempts; is it running, and is the URL right?")

    def _update(self, sparql: str) -> None:
        self._request(self.update_url, sparql.encode("utf-8"), "application/sparql-update", "*/*")

    def _select(self, sparql: str) -> list[dict[str, Any]]:
        data = json.loads(self._request(self.query_url, sparql.encode("utf-8"), "application/sparql-query",
                                        "application/sparql-results+json"))
        if "boolean" in data:
            return [{"ask": bool(data["boolean"])}]
        names = data["head"]["vars"]
        return [{n: _python(row.get(n)) for n in names} for row in data["results"]["bindings"]]

    def graph(self, graph: str) -> Graph:
        data = self._request(self.query_url, f"CONSTRUCT {{ ?s ?p ?o }} WHERE {{ GRAPH <{graph}> {{ ?s ?p ?o }} }}".encode(),
                             "application/sparql-query", "application/n-triples")
        return Graph().parse(data=data.decode("utf-8"), format="nt")

    def __len__(self) -> int:
        return int(self._select("SELECT (COUNT(*) AS ?n) WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }")[0]["n"])


def _python(term: dict[str, str] | None) -> Any:
    if term is None:
        return None
    if term["type"] == "literal" or term["type"] == "typed-literal":
        dt = term.get("datatype", "")
        if dt.endswith(("#double", "#float", "#decimal")):
            return float(term["value"])
        if dt.endswith(("#integer", "#int", "#long")):
            return int(term["value"])
        if dt.endswith("#boolean"):
            return term["value"] == "true"
    return term["value"]
