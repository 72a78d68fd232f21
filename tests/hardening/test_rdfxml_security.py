"""Loading an ontology reads the named files only: no external entity is expanded (XXE), no entity expansion runs
away ("billion laughs"), and nothing is fetched from the network, on the rdflib/Oxigraph path (``load_ontology``,
``load_domain``) and on the owlready2/HermiT path (``validate``). A loopback HTTP server records any request."""

from __future__ import annotations

import http.server
import shutil
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from kbrec import OntologyLoadError, load_domain, validate
from kbrec._resources import ontologies_dir
from kbrec.kb import load_ontology
from tests.conftest import requires_java

OFFICE_IMPORT = '<owl:imports rdf:resource="https://w3id.org/kbrec/ontologies/core"/>'
LABEL = '<rdfs:label xml:lang="en">office object</rdfs:label>'


@pytest.fixture
def server() -> Iterator[tuple[str, list[str]]]:
    """A loopback HTTP server answering every GET with an ontology-ish body; yields (base URL, paths requested)."""
    requests: list[str] = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # noqa: N802 - the http.server name
            requests.append(self.path)
            self.send_response(200)
            self.end_headers()
            self.wfile.write(b"NETWORK-MARKER")

        def log_message(self, *args: object) -> None:
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.02}, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}", requests
    finally:
        httpd.shutdown()
        httpd.server_close()


def office_copy(folder: Path, *replacements: tuple[str, str], catalog_extra: str = "") -> Path:
    shutil.copy(ontologies_dir() / "core.owl", folder)
    catalog = (ontologies_dir() / "catalog-v001.xml").read_text(encoding="utf-8")
    (folder / "catalog-v001.xml").write_text(catalog.replace("    </group>", catalog_extra + "    </group>"), encoding="utf-8")
    text = (ontologies_dir() / "office.owl").read_text(encoding="utf-8")
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new, 1)
    (folder / "office.owl").write_text(text, encoding="utf-8")
    return folder / "office.owl"


def all_text(path: Path) -> str:
    """Every term of every triple of the loaded ontology, as one string."""
    kb = load_ontology(path)
    return "\n".join(str(term) for quad in kb.dataset.quads((None, None, None, None)) for term in quad[:3])


def xxe_document(tmp_path: Path, base: str, use_entities: bool) -> Path:
    (tmp_path / "secret.txt").write_text("SECRET-MARKER")
    doctype = (f'<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [\n'
               f'  <!ENTITY xxe SYSTEM "file:///etc/passwd">\n'
               f'  <!ENTITY secret SYSTEM "file://{tmp_path}/secret.txt">\n'
               f'  <!ENTITY net SYSTEM "{base}/entity">\n'
               f'  <!ENTITY % remote SYSTEM "{base}/dtd">\n  %remote;\n]>')
    label = '<rdfs:label xml:lang="en">office object &xxe; &secret; &net;</rdfs:label>' if use_entities else LABEL
    return office_copy(tmp_path, ('<?xml version="1.0"?>', doctype), (LABEL, label))


@pytest.mark.parametrize("use_entities", [True, False], ids=["entities-used", "entities-declared-only"])
def test_external_entities_are_never_expanded_or_fetched(tmp_path: Path, server: tuple[str, list[str]], use_entities: bool) -> None:
    base, requests = server
    path = xxe_document(tmp_path, base, use_entities)
    passwd = Path("/etc/passwd").read_text(errors="replace").splitlines()[0] if Path("/etc/passwd").is_file() else "root:x:0:0"
    for load in (all_text, load_domain):
        try:
            loaded = load(path)
        except OntologyLoadError as exc:  # refusing the document is fine; quoting the file is not
            text = str(exc)
            assert str(path) in text
        else:
            text = loaded if isinstance(loaded, str) else repr(loaded)
        assert "SECRET-MARKER" not in text and passwd not in text and "NETWORK-MARKER" not in text
    assert requests == []


@requires_java
def test_validate_with_hermit_expands_no_entity_and_fetches_nothing(tmp_path: Path, server: tuple[str, list[str]]) -> None:
    base, requests = server
    path = xxe_document(tmp_path, base, use_entities=True)
    try:
        report = validate(path, reasoner="hermit")
        text = report.format()
    except OntologyLoadError as exc:
        text = str(exc)
    assert "SECRET-MARKER" not in text and "NETWORK-MARKER" not in text
    assert requests == []


def test_an_http_import_is_not_fetched(tmp_path: Path, server: tuple[str, list[str]]) -> None:
    base, requests = server
    path = office_copy(tmp_path, (OFFICE_IMPORT, f'{OFFICE_IMPORT}\n        <owl:imports rdf:resource="{base}/remote.owl"/>'))
    with pytest.raises(OntologyLoadError, match=r"imports <http://127\.0\.0\.1:\d+/remote\.owl>, which resolves to no local file"):
        load_ontology(path)
    with pytest.raises(OntologyLoadError):
        validate(path)
    assert requests == []


@requires_java
def test_an_import_by_another_iri_is_not_fetched_by_owlready2(tmp_path: Path, server: tuple[str, list[str]]) -> None:
    """Regression: the catalog maps an http:// IRI to core.owl, whose own IRI differs. kbrec resolves it locally,
    but owlready2, handed the RDF/XML, saw an import it had not loaded and downloaded it (HermiT validation)."""
    base, requests = server
    iri = f"{base}/kbrec-core.owl"
    path = office_copy(tmp_path, (OFFICE_IMPORT, f'<owl:imports rdf:resource="{iri}"/>'),
                       catalog_extra=f'        <uri id="mirror" name="{iri}" uri="core.owl"/>\n')
    assert load_domain(path).class_names
    report = validate(path, reasoner="hermit")
    assert report.conforms, report.format()
    assert requests == []


def test_entity_expansion_bomb_is_refused(tmp_path: Path) -> None:
    """Regression: Oxigraph's RDF/XML parser expands nested entities without limit (4.8 GB for this 1 kB file);
    expat, which now checks each file first, refuses it. Run in a child process with a 2 GB memory limit, so that a
    regression fails this test instead of the machine."""
    lol = "".join(f'<!ENTITY lol{i} "{("&lol%d;" % (i - 1)) * 10}">\n' for i in range(1, 10))
    path = office_copy(tmp_path, ('<?xml version="1.0"?>', f'<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [\n<!ENTITY lol0 "lol">\n{lol}]>'),
                       (LABEL, '<rdfs:label xml:lang="en">&lol9;</rdfs:label>'))
    code = ("import resource, sys\n"
            "resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"
            "from kbrec.kb import load_ontology\n"
            "from kbrec import OntologyLoadError\n"
            "try:\n    load_ontology(sys.argv[1])\n"
            "except OntologyLoadError as exc:\n    print(exc)\n    sys.exit(0)\n"
            "sys.exit('loaded')\n")
    done = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "amplification" in done.stdout and str(path) in done.stdout


def test_internal_entities_as_protege_writes_them_still_load(tmp_path: Path) -> None:
    doctype = ('<?xml version="1.0"?>\n<!DOCTYPE rdf:RDF [\n    <!ENTITY owl "http://www.w3.org/2002/07/owl#" >\n'
               '    <!ENTITY office "https://w3id.org/kbrec/ontologies/office#" >\n]>')
    path = office_copy(tmp_path, ('<?xml version="1.0"?>', doctype),
                       ('<owl:Class rdf:about="https://w3id.org/kbrec/ontologies/office#Object">', '<owl:Class rdf:about="&office;Object">'))
    assert load_domain(path).class_names == load_domain("office").class_names
