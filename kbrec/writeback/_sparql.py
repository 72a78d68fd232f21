"""A shared store: any SPARQL 1.1 Query/Update Protocol server given by URL (tested against the ``oxigraph`` server
on loopback; Fuseki and GraphDB speak the same protocol). A write is one update request, so the server applies it
as one transaction; transient failures are retried with exponential backoff."""

from __future__ import annotations

import contextlib
import http.client
import json
import os
import socket
import threading
import time
import urllib.parse
import warnings
from base64 import b64encode
from pathlib import Path
from typing import Any

from rdflib import Graph

from kbrec._errors import KbrecError
from kbrec.writeback._store import StoreBackend

__all__ = ["CONNECT_TIMEOUT", "DEFAULT_TIMEOUT", "MAX_RESPONSE_BYTES", "SparqlStore", "StoreResponseError",
           "StoreUnavailableError", "StoreWarning", "config_path", "oxigraph_executable", "store_credentials"]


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


class StoreResponseError(KbrecError, ValueError):
    """The server answered, but not as the SPARQL 1.1 Protocol says (a redirect, an error status, a body that is not
    SPARQL results, a response beyond the size limit); nothing it sent was taken for an answer."""


DEFAULT_TIMEOUT = 60.0
"""Seconds one request may take in all (connecting, the TLS handshake, sending, the whole answer)."""
CONNECT_TIMEOUT = 10.0
"""Seconds to connect (and to shake hands for https), at most the request's timeout."""
MAX_RESPONSE_BYTES = 512 * 2**20
"""Largest answer read (512 MiB; a 10,000-anchor graph is about 60 MB of N-Triples)."""


class SparqlStore(StoreBackend):
    """A SPARQL 1.1 Protocol server.

    Every request goes to the URL given, with no redirect followed (credentials never travel to another origin,
    https is never downgraded): a 3xx answer is an error that names where it pointed. Only a 2xx answer counts
    as success; a query's answer must be SPARQL JSON results. kbrec connects directly, without an HTTP proxy.

    Parameters
    ----------
    url : str
        The server's base URL (``http://127.0.0.1:7878``); queries go to ``<url>/query``, updates to
        ``<url>/update`` unless ``query_url`` / ``update_url`` say otherwise.
    retries : int, default=4
        Further attempts after a transient failure (connection refused or reset, 5xx, 429), waiting
        ``backoff`` × 2^attempt seconds in between. A timeout is not retried.
    timeout : float, default=60.0
        Seconds one request may take in all, from connecting to the last byte of the answer; connecting (and the
        TLS handshake) gets at most ``CONNECT_TIMEOUT`` (10 s) of it.
    max_response_bytes : int, default=512 MiB
        An answer beyond this is cut off with an error.
    credentials : tuple of (user, password), optional
        HTTP basic authentication. By default from :func:`store_credentials` (the environment, then the config
        file), never from the command line; never printed or logged.
    """

    def __init__(self, url: str, *, query_url: str | None = None, update_url: str | None = None, retries: int = 4,
                 backoff: float = 0.2, timeout: float = DEFAULT_TIMEOUT, max_response_bytes: int = MAX_RESPONSE_BYTES,
                 credentials: tuple[str, str] | None = None) -> None:
        parsed = _parse_url(url)
        base = url.rstrip("/")
        self.url = base
        self.query_url = query_url or f"{base}/query"
        self.update_url = update_url or f"{base}/update"
        for endpoint in (self.query_url, self.update_url):
            _parse_url(endpoint)
        if not timeout > 0:
            raise KbrecError(f"timeout {timeout!r}: give a number of seconds > 0")
        self.retries, self.backoff, self.timeout = retries, backoff, timeout
        self.max_response_bytes = max_response_bytes
        if parsed.username or parsed.password:
            raise KbrecError(f"{parsed.scheme}://{parsed.hostname}: the URL carries credentials, which would stay in the "
                             "shell history; put them in KBREC_STORE_USER / KBREC_STORE_PASSWORD or the config file")
        if credentials is None:
            credentials = store_credentials(base)
        self._auth = None if credentials is None else "Basic " + b64encode(":".join(credentials).encode()).decode()
        self._union: bool | None = None  # whether the server's default graph is the union of its named graphs

    def __repr__(self) -> str:  # never shows the credentials
        return f"SparqlStore({self.url!r})"

    def _request(self, url: str, body: bytes, content_type: str, accept: str) -> tuple[bytes, str]:
        """POST ``body`` to ``url``; the answer's body and content type. Retries transient failures."""
        headers = {"Content-Type": content_type, "Accept": accept}
        if self._auth:
            headers["Authorization"] = self._auth
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            try:
                status, reason, answer, location, body_bytes = _post(url, body, headers, self.timeout,
                                                                     self.max_response_bytes)
            except _Timeout as exc:
                raise StoreUnavailableError(f"{self.url}: no complete answer within {self.timeout:g} s ({exc}); is it "
                                            "a SPARQL server, and does the URL's scheme (http or https) match it? "
                                            "Raise the limit with --timeout") from None
            except _TooLarge:
                raise StoreResponseError(f"{self.url}: the answer exceeds {self.max_response_bytes:,} bytes; it was cut "
                                         "off (ask for less, or raise max_response_bytes)") from None
            except (OSError, http.client.HTTPException) as exc:
                last = exc
            else:
                if 200 <= status < 300:
                    return body_bytes, answer
                detail = _first_bytes(body_bytes)
                if 300 <= status < 400:
                    target = location or "(no Location given)"
                    raise StoreResponseError(f"{self.url}: HTTP {status} {reason}, a redirect to {target}; kbrec "
                                             "follows no redirects for SPARQL requests (the credentials would go "
                                             "along): give the final URL with --store")
                if status not in _TRANSIENT:
                    if status == 400:
                        raise KbrecError(f"{self.url}: the server refused the request: {detail}")
                    raise StoreResponseError(f"{self.url}: HTTP {status} {reason}: {detail}")
                last = StoreUnavailableError(f"HTTP {status} {reason}: {detail}")
            if attempt < self.retries:
                time.sleep(self.backoff * 2**attempt)
        raise StoreUnavailableError(f"{self.url}: the SPARQL server is unreachable ({last}) after {self.retries + 1} "
                                    "attempts; is it running, and is the URL right?")

    def _update(self, sparql: str) -> None:
        self._request(self.update_url, sparql.encode("utf-8"), "application/sparql-update", "*/*")

    def _select(self, sparql: str) -> list[dict[str, Any]]:
        data, content_type = self._request(self.query_url, sparql.encode("utf-8"), "application/sparql-query",
                                           "application/sparql-results+json")
        rows = _results(data, content_type, self.url)
        if not rows and self._union is None:
            self._union = self._default_graph_is_union()
        if not rows and self._union is False:
            warnings.warn(StoreWarning(f"{self.url}: the server's default graph is not the union of its named graphs, "
                                       "and kbrec keeps every robot's world in a named graph, so a query without "
                                       "GRAPH sees none of it. Start the server so that it queries the union (oxigraph "
                                       "serve --union-default-graph; Fuseki: tdb2:unionDefaultGraph true), or "
                                       "write GRAPH ?g { ... } in the query"), stacklevel=3)
        return rows

    def _default_graph_is_union(self) -> bool | None:
        """False when the named graphs hold statements that the default graph does not show; None if unknown."""
        try:
            named = _results(*self._request(self.query_url, b"ASK { GRAPH ?g { ?s ?p ?o } }", "application/sparql-query",
                                            "application/sparql-results+json"), self.url)
            default = _results(*self._request(self.query_url, b"ASK { ?s ?p ?o }", "application/sparql-query",
                                              "application/sparql-results+json"), self.url)
        except KbrecError:
            return None
        return not (named == [{"ask": True}] and default == [{"ask": False}])

    def graph(self, graph: str) -> Graph:
        data, _ = self._request(self.query_url,
                                f"CONSTRUCT {{ ?s ?p ?o }} WHERE {{ GRAPH <{graph}> {{ ?s ?p ?o }} }}".encode(),
                                "application/sparql-query", "application/n-triples")
        try:
            return Graph().parse(data=data.decode("utf-8"), format="nt")
        except Exception as exc:  # rdflib raises its parser's own types
            raise StoreResponseError(f"{self.url}: the answer to a CONSTRUCT is not N-Triples ({type(exc).__name__}); "
                                     f"it begins {_first_bytes(data)}") from None

    def __len__(self) -> int:
        return int(self._select("SELECT (COUNT(*) AS ?n) WHERE { { ?s ?p ?o } UNION { GRAPH ?g { ?s ?p ?o } } }")[0]["n"])


class StoreWarning(UserWarning):
    """Something about a store that makes answers look empty or wrong, without being an error."""


class _Timeout(Exception):
    pass


class _TooLarge(Exception):
    pass


def _parse_url(url: str) -> urllib.parse.ParseResult:
    try:
        parsed = urllib.parse.urlparse(url)
        parsed.port  # noqa: B018 - raises for a port that is not a number
    except ValueError as exc:
        raise KbrecError(f"{url!r} is not a valid URL ({exc}); give one like http://127.0.0.1:7878") from None
    if parsed.scheme not in ("http", "https") or not parsed.hostname:
        raise KbrecError(f"{url!r} is not a SPARQL server URL; give one like http://127.0.0.1:7878")
    return parsed


def _post(url: str, body: bytes, headers: dict[str, str], timeout: float,
          limit: int) -> tuple[int, str, str, str | None, bytes]:
    """One POST, bounded in time as a whole (a watchdog shuts the socket at the deadline, so a server that never
    answers or trickles cannot hold it) and in size. Returns status, reason, content type, Location and body."""
    parsed = urllib.parse.urlparse(url)
    cls = http.client.HTTPSConnection if parsed.scheme == "https" else http.client.HTTPConnection
    conn = cls(parsed.hostname, parsed.port, timeout=min(CONNECT_TIMEOUT, timeout))
    expired = threading.Event()

    def cut() -> None:
        expired.set()
        sock = conn.sock
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)

    watchdog = threading.Timer(timeout, cut)
    watchdog.daemon = True
    watchdog.start()
    try:
        path = (parsed.path or "/") + (f"?{parsed.query}" if parsed.query else "")
        conn.request("POST", path, body=body, headers=headers)
        response = conn.getresponse()
        chunks, size = [], 0
        while chunk := response.read1(65536):
            size += len(chunk)
            if size > limit:
                raise _TooLarge()
            chunks.append(chunk)
        if expired.is_set():
            raise _Timeout("the answer stopped at the deadline")
        return (response.status, response.reason, response.getheader("Content-Type", ""),
                response.getheader("Location"), b"".join(chunks))
    except (OSError, http.client.HTTPException) as exc:
        if expired.is_set() or isinstance(exc, TimeoutError):
            raise _Timeout(f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__) from None
        raise
    finally:
        watchdog.cancel()
        conn.close()


def _first_bytes(data: bytes, n: int = 200) -> str:
    text = data[:n].decode("utf-8", "replace").replace("\n", " ").strip()
    return repr(text + ("..." if len(data) > n else "")) if text else "(an empty body)"


def _results(data: bytes, content_type: str, url: str) -> list[dict[str, Any]]:
    """Rows of a SPARQL JSON results document; anything else is a ``StoreResponseError`` that shows its start."""
    what = "an HTML page (a login page or a proxy?)" if "html" in content_type.lower() else None
    try:
        doc = json.loads(data)
        if isinstance(doc, dict) and isinstance(doc.get("boolean"), bool):
            return [{"ask": doc["boolean"]}]
        names = doc["head"]["vars"]
        rows = [{n: _python(row.get(n)) for n in names} for row in doc["results"]["bindings"]]
    except (ValueError, KeyError, TypeError, AttributeError):
        raise StoreResponseError(f"{url}: the answer is not SPARQL JSON results but {what or 'something else'} "
                                 f"(Content-Type {content_type or 'none'}); it begins {_first_bytes(data)}") from None
    return rows


def _python(term: dict[str, str] | None) -> Any:
    if term is None:
        return None
    if not isinstance(term, dict) or not isinstance(term.get("value"), str):
        raise TypeError("a binding is not a SPARQL JSON term")
    if term.get("type") == "literal" or term["type"] == "typed-literal":
        dt = term.get("datatype", "")
        if dt.endswith(("#double", "#float", "#decimal")):
            return float(term["value"])
        if dt.endswith(("#integer", "#int", "#long")):
            return int(term["value"])
        if dt.endswith("#boolean"):
            return term["value"] == "true"
    return term["value"]
