"""The shared store against a real SPARQL server: the oxigraph server process (from PyPI), started on a free
loopback port for these tests. Two robots write concurrently; nothing is lost. One test suite for both backends."""

from __future__ import annotations

import socket
import subprocess
import threading
import time

import pytest

from kbrec import load_domain
from kbrec.anchoring import Anchor
from kbrec.writeback import SparqlStore, StoreUnavailableError, WorldStore, WriteContext, export_owl, oxigraph_executable

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

PREFIX = "PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#>\n"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_oxigraph(*options: str) -> tuple[subprocess.Popen, str]:
    """An ``oxigraph serve`` process on a free loopback port, answering; its URL."""
    exe = oxigraph_executable()
    if exe is None:
        pytest.fail("the oxigraph server is a test dependency (pip install -e '.[test]')")
    port = free_port()
    proc = subprocess.Popen([exe, "serve", "--bind", f"127.0.0.1:{port}", *options],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    store = SparqlStore(url, retries=0)
    for _ in range(100):
        try:
            store.query("ASK { }")
            return proc, url
        except StoreUnavailableError:
            time.sleep(0.05)
    proc.kill()
    pytest.fail("the oxigraph server did not start")


@pytest.fixture(scope="module")
def server():
    proc, url = start_oxigraph("--union-default-graph")
    yield url
    proc.terminate()
    proc.wait(timeout=10)


@pytest.fixture(scope="module")
def tabletop():
    return load_domain("tabletop")


def make_anchors(domain, robot: str, n: int) -> list[Anchor]:
    names = domain.class_names
    return [Anchor.from_distribution(id=f"anchor-{i:06d}", distribution={c: (0.8 if c == names[i % 9] else 0.025) for c in names},
                                     centroid=(0.3 * i, 1.0 if robot == "r1" else -1.0, 0.76), extents=(0.1, 0.05, 0.03),
                                     last_seen=2.0, observations=2) for i in range(n)]


@pytest.fixture(params=["embedded", "server"])
def backend(request, server):
    if request.param == "embedded":
        return WorldStore()
    store = SparqlStore(server)
    store._update("DROP ALL")
    return store


def test_both_backends_write_and_answer_alike(backend, tabletop, tmp_path) -> None:
    backend.write(make_anchors(tabletop, "r1", 30), tabletop, WriteContext(robot="r1"))
    backend.write(make_anchors(tabletop, "r1", 20), tabletop, WriteContext(robot="r1"))  # replaces r1's world
    rows = backend.query(PREFIX + "SELECT (COUNT(?a) AS ?n) WHERE { ?a a kbrec:Anchor }")
    assert rows == [{"n": 20}]
    mugs = backend.query(PREFIX + "SELECT ?a WHERE { ?a a ?cls }", cls="https://w3id.org/kbrec/ontologies/tabletop#Mug")
    assert len(mugs) == sum(1 for i in range(20) if tabletop.class_names[i % 9] == "Mug")
    assert backend.query(PREFIX + "SELECT ?a WHERE { ?a a ?cls }", cls='x" } DROP ALL { "') == []
    path = export_owl(backend, tabletop, tmp_path / "w.owl", WriteContext(robot="r1"))
    assert path.stat().st_size > 1000


def test_two_robots_write_concurrently_and_nothing_is_lost(server, tabletop) -> None:
    SparqlStore(server)._update("DROP ALL")
    errors: list[BaseException] = []

    def robot(name: str) -> None:
        store = SparqlStore(server)
        try:
            for n in range(5, 45, 5):  # eight rewrites of a growing world
                store.write(make_anchors(tabletop, name, n), tabletop, WriteContext(robot=name))
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=robot, args=(r,)) for r in ("r1", "r2")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    rows = SparqlStore(server).query(PREFIX + "SELECT ?g (COUNT(?a) AS ?n) WHERE { GRAPH ?g { ?a a kbrec:Anchor } } "
                                              "GROUP BY ?g ORDER BY ?g")
    assert [(r["g"].rsplit("/", 1)[1], r["n"]) for r in rows] == [("r1", 40), ("r2", 40)]


def test_an_unreachable_server_is_a_clear_error(tabletop) -> None:
    store = SparqlStore(f"http://127.0.0.1:{free_port()}", retries=1, backoff=0.01)
    with pytest.raises(StoreUnavailableError, match=r"unreachable .* after 2 attempts; is it running"):
        store.write(make_anchors(tabletop, "r1", 2), tabletop)


def test_credentials_come_from_the_environment_and_are_never_shown(monkeypatch) -> None:
    monkeypatch.setenv("KBREC_STORE_USER", "waiter")
    monkeypatch.setenv("KBREC_STORE_PASSWORD", "s3cret")
    store = SparqlStore("http://127.0.0.1:1")
    assert store._auth and "s3cret" not in repr(store) and "waiter" not in repr(store)


def _recording_server(status: int):
    """A loopback HTTP endpoint that records the Authorization header it gets and answers ``status`` (401 or an
    empty SPARQL JSON result): it checks what kbrec's client sends, not a SPARQL implementation."""
    import http.server
    import threading

    seen: list[str | None] = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_POST(self) -> None:  # noqa: N802 - the http.server API
            self.rfile.read(int(self.headers.get("Content-Length", 0)))
            seen.append(self.headers.get("Authorization"))
            body = b'{"head": {"vars": []}, "results": {"bindings": []}}' if status == 200 else b"who are you?"
            self.send_response(status)
            self.send_header("Content-Type", "application/sparql-results+json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args: object) -> None:
            pass

    server = http.server.HTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, seen


def test_credentials_from_the_config_file_are_sent_and_never_shown(tmp_path, monkeypatch) -> None:
    import base64

    from kbrec._errors import KbrecError

    monkeypatch.delenv("KBREC_STORE_USER", raising=False)
    server, seen = _recording_server(200)
    url = f"http://127.0.0.1:{server.server_address[1]}"
    config = tmp_path / "stores.toml"
    config.write_text(f'["{url}"]\nuser = "waiter"\npassword = "s3cret"\n')
    monkeypatch.setenv("KBREC_STORE_CONFIG", str(config))
    config.chmod(0o644)
    with pytest.raises(KbrecError, match="others may read it; run chmod 600"):
        SparqlStore(url)
    config.chmod(0o600)
    SparqlStore(url, retries=0).query("ASK {}")
    assert seen[-1] == "Basic " + base64.b64encode(b"waiter:s3cret").decode()
    server.shutdown()

    denied, _ = _recording_server(401)
    config.write_text(f'["http://127.0.0.1:{denied.server_address[1]}"]\nuser = "waiter"\npassword = "s3cret"\n')
    config.chmod(0o600)
    with pytest.raises(KbrecError) as refused:
        SparqlStore(f"http://127.0.0.1:{denied.server_address[1]}", retries=0).query("ASK {}")
    assert "401" in str(refused.value) and "s3cret" not in str(refused.value) and "waiter" not in str(refused.value)
    denied.shutdown()
    with pytest.raises(KbrecError, match="carries credentials"):
        SparqlStore("http://waiter:s3cret@127.0.0.1:7878")


def test_both_backends_take_entailments_and_drop_them_with_the_next_write(backend, tabletop) -> None:
    from kbrec.writeback import write_inferences

    from .test_inference import COMPLETE, settings
    from .test_place_settings import TABLE

    anchors = settings(tabletop)
    backend.write(anchors, tabletop, WriteContext(robot="r1"), support=TABLE)
    report = write_inferences(backend, tabletop, WriteContext(robot="r1"), reasoner="owlrl")
    assert report.relations > 0
    assert [r["a"].rsplit("/", 1)[1] for r in backend.query(COMPLETE)] == ["anchor-000000"]
    backend.write(anchors[:4], tabletop, WriteContext(robot="r1"), support=TABLE)
    assert backend.query(COMPLETE) == []
    assert backend.query(f"ASK {{ GRAPH <{WriteContext(robot='r1').inferred_graph.value}> {{ ?s ?p ?o }} }}") == [{"ask": False}]
