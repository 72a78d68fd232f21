"""Mutated shipped ontologies: ``kbrec.load_domain`` and ``kbrec validate`` must name the file and say what is wrong,
never end in a bare traceback."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from kbrec import OntologyLoadError, load_domain
from kbrec._resources import ontologies_dir
from tests.conftest import requires_java

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

K = "https://w3id.org/kbrec/ontologies/core#"
OFFICE = "https://w3id.org/kbrec/ontologies/office#"
DECIMAL = "http://www.w3.org/2001/XMLSchema#decimal"
HEIGHT = f'<owl:hasValue rdf:datatype="{DECIMAL}">0.74</owl:hasValue>'
CORE_HEAD = '<owl:Ontology rdf:about="https://w3id.org/kbrec/ontologies/core">'


@dataclass(frozen=True)
class Mutation:
    name: str
    office: tuple[tuple[str, str], ...] = ()
    core: tuple[tuple[str, str], ...] = ()
    expect: str = ""           # in load_domain's message
    validate_expect: str = ""  # in validate's problems (default: expect)
    count: int = 1             # replacements per pattern (0: all)


def _subclass(child: str, parent: str) -> tuple[str, str]:
    head = f'<owl:Class rdf:about="{OFFICE}{child}">'
    return head, f'{head}\n        <rdfs:subClassOf rdf:resource="{OFFICE}{parent}"/>'


MUTATIONS = [
    Mutation("drop-occurrence-axiom", office=((f'        <kbrec:frequencyOfOccurrence rdf:resource="{K}low"/>\n', ""),),
             expect="TableSide (office.owl) has no kbrec:frequencyOfOccurrence", validate_expect="has no kbrec:frequencyOfOccurrence"),
    Mutation("drop-qualitative-number", core=(('<kbrec:occurrenceProbability rdf:datatype="http://www.w3.org/2001/XMLSchema#decimal">0.6</kbrec:occurrenceProbability>', ""),),
             expect="lacks a numeric kbrec:occurrenceProbability", validate_expect="occurrenceProbability"),
    Mutation("typical-value-as-dateTime", office=((HEIGHT, HEIGHT.replace("#decimal", "#dateTime")),), count=0,
             expect="hasCentroidHeight of class TableTop (office.owl) is '0.74', not a number", validate_expect="is not a number"),
    Mutation("typical-value-of-unknown-datatype", office=((HEIGHT, HEIGHT.replace(DECIMAL, "http://example.org/metres")),), count=0,
             expect="not a number", validate_expect="is not a number"),
    Mutation("typical-value-beyond-the-float-range", office=((HEIGHT, HEIGHT.replace("0.74", "1" + "0" * 400)),), count=0,
             expect="hasCentroidHeight of class TableTop (office.owl) is inf, not a finite number", validate_expect="is not a number"),
    Mutation("typical-value-NaN", office=((HEIGHT, HEIGHT.replace("0.74", "NaN").replace("#decimal", "#double")),), count=0,
             expect="is nan, not a finite number", validate_expect="is not a number"),
    Mutation("typical-value-1e308", office=((HEIGHT, HEIGHT.replace("0.74", "1e308").replace("#decimal", "#double")),), count=0,
             expect="hasCentroidHeight of class TableTop (office.owl) is 1e+308, outside the property's plausible range [0, 100]",
             validate_expect="outside the property's plausible range"),
    Mutation("height-of-10-km", office=((HEIGHT, HEIGHT.replace("0.74", "10000.0")),), count=0,
             expect="is 10000, outside the property's plausible range [0, 100] m", validate_expect="plausible range"),
    Mutation("two-typical-values", office=((f'<owl:Class rdf:about="{OFFICE}TableTop">',
                                            f'<owl:Class rdf:about="{OFFICE}TableTop">\n        <rdfs:subClassOf><owl:Restriction>'
                                            f'<owl:onProperty rdf:resource="{K}hasCentroidHeight"/><owl:hasValue '
                                            f'rdf:datatype="{DECIMAL}">0.9</owl:hasValue></owl:Restriction></rdfs:subClassOf>'),),
             expect="class TableTop (office.owl) has 2 typical values for hasCentroidHeight (0.74, 0.9)",
             validate_expect="has two typical values for"),
    Mutation("two-occurrence-frequencies", office=((f'<kbrec:frequencyOfOccurrence rdf:resource="{K}veryHigh"/>',
                                                    f'<kbrec:frequencyOfOccurrence rdf:resource="{K}veryHigh"/>\n        '
                                                    f'<kbrec:frequencyOfOccurrence rdf:resource="{K}low"/>'),),
             expect="has 2 kbrec:frequencyOfOccurrence values (low, veryHigh)", validate_expect="frequencyOfOccurrence"),
    Mutation("subclass-cycle", office=(_subclass("Building", "Floor"),),
             expect="class Building (office.owl) is its own superclass: Building SubClassOf Floor SubClassOf Building",
             validate_expect="a cycle in the class hierarchy"),
    Mutation("subclass-cycle-of-leaves", office=(_subclass("TableTop", "ChairSeat"), _subclass("ChairSeat", "TableTop")),
             expect="ChairSeat SubClassOf TableTop SubClassOf ChairSeat", validate_expect="a cycle in the class hierarchy"),
    Mutation("import-loop", core=((CORE_HEAD, f'{CORE_HEAD}\n        <owl:imports rdf:resource="https://w3id.org/kbrec/ontologies/office"/>'),),
             expect="import cycle https://w3id.org/kbrec/ontologies/office -> https://w3id.org/kbrec/ontologies/core -> "
                    "https://w3id.org/kbrec/ontologies/office; remove one of these owl:imports"),
    Mutation("import-by-version-iri", office=(('<owl:imports rdf:resource="https://w3id.org/kbrec/ontologies/core"/>',
                                               '<owl:imports rdf:resource="https://w3id.org/kbrec/ontologies/2026-12-16/core"/>'),),
             expect=""),  # valid: it must load and validate offline (owlready2 used to download it)
    Mutation("unknown-qualitative-value", office=((f'<kbrec:frequencyOfOccurrence rdf:resource="{K}veryHigh"/>',
                                                   f'<kbrec:frequencyOfOccurrence rdf:resource="{K}sometimes"/>'),),
             expect="'sometimes', which is not a qualitative value", validate_expect="must be one of the qualitative values"),
    Mutation("qualitative-value-as-text", office=((f'<kbrec:frequencyOfOccurrence rdf:resource="{K}veryHigh"/>',
                                                   "<kbrec:frequencyOfOccurrence>veryHigh</kbrec:frequencyOfOccurrence>"),),
             expect="'veryHigh', which is not a qualitative value", validate_expect="must be one of the qualitative values"),
    Mutation("mismatched-tag", office=(("</owl:Ontology>", "</owl:Ontolog>"),), expect="not well-formed RDF/XML: line 25"),
    Mutation("truncated-at-a-line", office=(("</rdf:RDF>", ""),), expect="the file is truncated"),
    Mutation("broken-iri", office=((f'<owl:Class rdf:about="{OFFICE}TableTop">', '<owl:Class rdf:about="http://exa mple.org/ bad">'),),
             expect="Invalid IRI code point"),
]


def make(folder: Path, m: Mutation) -> Path:
    """Copies of office.owl, core.owl and the catalog in ``folder``, with the mutation's replacements (each must match)."""
    folder.mkdir(parents=True)
    shutil.copy(ontologies_dir() / "catalog-v001.xml", folder)
    for name, replacements in (("core.owl", m.core), ("office.owl", m.office)):
        text = (ontologies_dir() / name).read_text(encoding="utf-8")
        for old, new in replacements:
            assert old in text, f"mutation target not found: {old!r}"
            text = text.replace(old, new, m.count if m.count > 0 else -1)
        (folder / name).write_text(text, encoding="utf-8")
    return folder / "office.owl"


@pytest.fixture(scope="module")
def mutated_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("mutated")
    files = {m.name: make(base / m.name, m) for m in MUTATIONS}
    truncated = base / "truncated-mid-file"
    truncated.mkdir()
    shutil.copy(ontologies_dir() / "core.owl", truncated)
    shutil.copy(ontologies_dir() / "catalog-v001.xml", truncated)
    lines = (ontologies_dir() / "office.owl").read_bytes().split(b"\n")
    (truncated / "office.owl").write_bytes(b"\n".join(lines[: len(lines) // 2]) + b"\n")  # Oxigraph alone accepts this
    files["truncated-mid-file"] = truncated / "office.owl"
    for name, data in (("random-bytes", bytes(range(256)) * 4), ("empty", b""), ("not-utf-8", b'<?xml version="1.0"?>\n<rdf:RDF \xff\xfe/>')):
        (base / name).mkdir()
        (base / name / "office.owl").write_bytes(data)
        files[name] = base / name / "office.owl"
    return files


EXPECT = {m.name: m.expect for m in MUTATIONS} | {"truncated-mid-file": "the file is truncated", "random-bytes": "not well-formed",
                                                  "empty": "not well-formed", "not-utf-8": "not well-formed"}
VALIDATE_EXPECT = EXPECT | {m.name: m.validate_expect or m.expect for m in MUTATIONS}


@pytest.mark.parametrize("name", list(EXPECT))
def test_load_domain_names_the_file_and_the_problem(mutated_files: dict[str, Path], name: str) -> None:
    path = mutated_files[name]
    if not EXPECT[name]:
        assert load_domain(path).class_names  # a valid variant
        return
    with pytest.raises(OntologyLoadError) as info:
        load_domain(path)
    text = str(info.value)
    assert text.startswith(str(path.parent)) and EXPECT[name] in text, text  # the import loop is reported in core.owl
    assert "Traceback" not in text


@requires_java
def test_kbrec_validate_reports_every_mutation_without_a_traceback(mutated_files: dict[str, Path]) -> None:
    """One ``kbrec validate --json`` run over every mutated file (the CLI exactly as a user runs it, with HermiT)."""
    paths = [str(mutated_files[name]) for name in EXPECT]
    done = subprocess.run([str(Path(sys.executable).with_name("kbrec")), "validate", "--json", *paths],
                          capture_output=True, text=True, timeout=300)
    assert "Traceback" not in done.stdout + done.stderr, done.stderr
    assert done.returncode == 2, done.stderr  # some files are unreadable (exit 2 outranks 1)
    reports = {r["path"]: r for r in json.loads(done.stdout)}
    by_name = {name: reports[str(mutated_files[name])] for name in EXPECT}
    for name, report in by_name.items():
        expected = VALIDATE_EXPECT[name]
        if not expected:
            assert report["conforms"], (name, report)  # the version-IRI import validates offline
            continue
        assert not report["conforms"], (name, report)
        text = report.get("error") or " | ".join(p["message"] for p in report["problems"])
        assert expected in text, (name, text)
        assert all(p["file"] and p["message"] for p in report.get("problems", [])), (name, report)
