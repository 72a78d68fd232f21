"""The SPARQL client against servers that misbehave (issue 19, findings 2, 3, 4, 6 and 12): real loopback HTTP
servers that redirect to another origin, answer updates with a login page or garbage, never answer, trickle,
stream without end or answer queries with HTML; and a real ``oxigraph serve`` without ``--union-default-graph``."""

from __future__ import annotations

import http.server
import socket
import threading
import time
from collections.abc import Callable, Iterator

import pytest

from kbrec import load_domain
from kbrec.cli import main
from kbrec.writeback import SparqlStore, StoreUnavailableError, WriteBackError, WriteContext
from kbrec.writeback import StoreResponseError, StoreWarning

from .test_sparql_server import make_anchors, start_oxigraph

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

COUNT_ZERO = (b'{"head": {"vars": ["n"]}, "results": {"bindings": [{"n": {"type": "literal", "value": "0", '
              b'"datatype": "http://www.w3.org/2001/XMLSchema#integer"}}]}}')
LOGIN_PAGE = b"<!DOCTYPE html><html><body><form action='/login'><input type='password'></form></body></html>"


class _Recorder:
    """What a server received: (path, Authorization header) per request."""

    def __init__(self) -> None:
        self.requests: list[tuple[str, str | None]] = []


def _serve(answer: Callable[[http.server.BaseHTTPRequestHandler], None]) -> Iterator[tuple[str, _Recorder]]:
    recorder = _Recorder()

    class Handler(http.server.BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def do_POST(self) -> None:  # noqa: N802 - the http.server API
            self.rfile.read(int(self.headers.get("Content-Length", 0)))
            recorder.requests.append((self.path, self.headers.get("Authorization")))
            try:
                answer(self)
            except (BrokenPipeError, ConnectionResetError):  # the client gave up, as it should
                pass

        def log_message(self, *args: object) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}", recorder
    server.shutdown()
    server.server_close()


def _reply(handler: http.server.BaseHTTPRequestHandler, status: int, body: bytes, content_type: str,
           **headers: str) -> None:
    handler.send_response(status)
    handler.send_header("Content-Type", content_type)
    handler.send_header("Content-Length", str(len(body)))
    for name, value in headers.items():
        handler.send_header(name, value)
    handler.end_headers()
    handler.wfile.write(body)


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


@pytest.fixture
def elsewhere():
    """Another origin, which must never be reached: it answers every query as a server would."""
    yield from _serve(lambda h: _reply(h, 200, COUNT_ZERO, "application/sparql-results+json"))


@pytest.fixture
def redirecting(elsewhere):
    target, _ = elsewhere
    yield from _serve(lambda h: _reply(h, 302, b"", "text/plain", Location=f"{target}{h.path}"))


def test_no_redirect_is_followed_and_credentials_never_reach_another_origin(redirecting, elsewhere, tabletop) -> None:
    url, seen = redirecting
    _, other = elsewhere
    store = SparqlStore(url, retries=0, credentials=("waiter", "s3cret"))
    with pytest.raises(StoreResponseError, match=r"HTTP 302 .*a redirect to http://127\.0\.0\.1:\d+/query; kbrec "
                                                 r"follows no redirects"):
        store.query("SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o }")
    with pytest.raises(StoreResponseError, match="HTTP 302"):
        store.write(make_anchors(tabletop, "r1", 3), tabletop)
    assert seen.requests and all(auth is not None for _, auth in seen.requests)  # the server asked did get them
    assert other.requests == []  # the other origin got nothing at all


@pytest.mark.parametrize("body,content_type", [(LOGIN_PAGE, "text/html"), (b"\x00\xffgarbage", "application/octet-stream")],
                         ids=["login-page", "garbage"])
def test_a_write_answered_200_by_a_non_store_is_caught_by_verify(body, content_type, tabletop, tmp_path, capsys) -> None:
    def answer(h: http.server.BaseHTTPRequestHandler) -> None:
        if h.path == "/update":
            _reply(h, 200, body, content_type)
        else:
            _reply(h, 200, COUNT_ZERO, "application/sparql-results+json")

    for url, _ in _serve(answer):
        store = SparqlStore(url, retries=0)
        store.write(make_anchors(tabletop, "r1", 3), tabletop)  # 200 is the protocol's success: accepted
        with pytest.raises(WriteBackError, match=r"answered the write as a success but holds 0 anchors there, not "
                                                 r"the 3 written"):
            store.write(make_anchors(tabletop, "r1", 3), tabletop, verify=True)
        scenes = tmp_path / "scenes.jsonl"
        assert main(["synth", "tabletop", "-n", "2", "--seed", "1", "-o", str(scenes), "-q"]) == 0
        model = tmp_path / "m.npz"
        assert main(["train", "tabletop", "-n", "60", "-o", str(model)]) == 0
        capsys.readouterr()
        assert main(["recognize", str(model), "--scenes", str(scenes), "--store", url, "--verify"]) == 2
        captured = capsys.readouterr()
        assert "holds 0 anchors there" in captured.err and "nothing was written" in captured.err
        assert "scene synthetic-0" in captured.out  # the recognition itself is not lost


def test_an_update_answered_302_fails_with_the_status(redirecting, tabletop) -> None:
    url, _ = redirecting
    with pytest.raises(StoreResponseError, match="HTTP 302"):
        SparqlStore(url, retries=0).write(make_anchors(tabletop, "r1", 3), tabletop)


def _raw_server(behaviour: Callable[[socket.socket], None]) -> Iterator[str]:
    """A loopback TCP server that hands each connection to ``behaviour`` (in a thread)."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    stop = threading.Event()

    def loop() -> None:
        while not stop.is_set():
            try:
                conn, _ = listener.accept()
            except OSError:
                return
            threading.Thread(target=behaviour, args=(conn,), daemon=True).start()

    threading.Thread(target=loop, daemon=True).start()
    yield f"127.0.0.1:{listener.getsockname()[1]}"
    stop.set()
    listener.close()


def _silent(conn: socket.socket) -> None:
    time.sleep(30)
    conn.close()


def _trickle(conn: socket.socket) -> None:
    conn.recv(65536)
    try:
        conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: application/sparql-results+json\r\nContent-Length: 100000\r\n\r\n")
        for _ in range(300):
            conn.sendall(b" ")
            time.sleep(0.1)
    except OSError:
        pass
    conn.close()


def _endless(conn: socket.socket) -> None:
    conn.recv(65536)
    try:
        conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: application/sparql-results+json\r\n\r\n")
        chunk = b"[" * 65536
        while True:
            conn.sendall(chunk)
    except OSError:
        pass
    conn.close()


@pytest.mark.parametrize("behaviour,scheme", [(_silent, "http"), (_trickle, "http"), (_silent, "https")],
                         ids=["never-answers", "trickles-1-byte-per-100-ms", "https-to-a-silent-server"])
def test_a_server_that_hangs_or_trickles_is_a_timeout_not_a_hang(behaviour, scheme) -> None:
    for address in _raw_server(behaviour):
        store = SparqlStore(f"{scheme}://{address}", retries=2, timeout=1.0)
        start = time.perf_counter()
        with pytest.raises(StoreUnavailableError, match=r"no complete answer within 1 s"):
            store.query("ASK { }")
        assert time.perf_counter() - start < 10  # one attempt of 1 s: a timeout is not retried


def test_https_to_a_plain_http_server_fails_at_once() -> None:
    for url, _ in _serve(lambda h: _reply(h, 200, COUNT_ZERO, "application/sparql-results+json")):
        with pytest.raises(StoreUnavailableError, match="unreachable"):
            SparqlStore(url.replace("http://", "https://"), retries=0, timeout=5.0).query("ASK { }")


def test_an_endless_answer_is_cut_off_at_the_size_limit() -> None:
    import resource

    for address in _raw_server(_endless):
        store = SparqlStore(f"http://{address}", retries=0, timeout=30.0, max_response_bytes=8 * 2**20)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        with pytest.raises(StoreResponseError, match=r"the answer exceeds 8,388,608 bytes"):
            store.query("ASK { }")
        assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200 * 1024  # KB: no unbounded growth


@pytest.mark.parametrize("body,content_type,shown", [
    (b"<html><body>Please log in</body></html>", "text/html", "an HTML page"),
    (b"\x00\x01 not json", "application/sparql-results+json", "something else"),
    (b'{"head": {"vars": ["n"]}, "results": {"bindings": [{"n": {"type": "literal"}}]}}',
     "application/sparql-results+json", "something else"),
    (b'{"rows": []}', "application/json", "something else"),
], ids=["html", "garbage", "binding-without-value", "wrong-shape"])
def test_a_query_answer_that_is_not_sparql_results_is_a_clear_error(body, content_type, shown, capsys) -> None:
    for url, _ in _serve(lambda h: _reply(h, 200, body, content_type)):
        with pytest.raises(StoreResponseError, match=f"the answer is not SPARQL JSON results but {shown}"):
            SparqlStore(url, retries=0).query("SELECT ?n WHERE { ?s ?p ?n }")
        assert main(["query", "--store", url, "SELECT ?n WHERE { ?s ?p ?n }"]) == 2
        err = capsys.readouterr().err
        assert "not SPARQL JSON results" in err and "Traceback" not in err


@pytest.mark.parametrize("url", ["http://[::1", "http://host:notaport", "ftp://example.org"])
def test_a_malformed_store_url_is_a_clear_error(url, capsys) -> None:
    assert main(["query", "--store", url, "ASK { }"]) == 2
    err = capsys.readouterr().err
    assert "URL" in err and "Traceback" not in err


def test_a_server_without_the_union_default_graph_is_detected(tabletop, capsys) -> None:
    proc, url = start_oxigraph()  # without --union-default-graph
    try:
        store = SparqlStore(url, retries=0)
        store.write(make_anchors(tabletop, "r1", 5), tabletop, WriteContext(robot="r1"), verify=True)
        query = "PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#> SELECT ?a WHERE { ?a a kbrec:Anchor }"
        with pytest.warns(StoreWarning, match="default graph is not the union of its named graphs"):
            assert store.query(query) == []
        assert main(["query", "--store", url, query]) == 0
        assert "--union-default-graph" in capsys.readouterr().err
    finally:
        proc.terminate()
        proc.wait(timeout=10)
