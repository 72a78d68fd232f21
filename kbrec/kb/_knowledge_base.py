"""Load an ontology with its imports (offline, through the catalog) into an Oxigraph-backed rdflib dataset."""

from __future__ import annotations

import contextlib
import functools
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path
from xml.parsers import expat

import pyoxigraph as ox
from oxrdflib import OxigraphStore
from rdflib import BNode, Dataset, Graph, Literal, URIRef
from rdflib.namespace import OWL, RDF

from kbrec._errors import OntologyLoadError
from kbrec._resources import queries_dir
from kbrec.kb._catalog import CATALOG_NAME, read_catalog

__all__ = ["OntologyDocument", "KnowledgeBase", "load_ontology", "query_text", "quiet_ill_typed_literals"]

Row = dict[str, object]


@dataclass(frozen=True, slots=True)
class OntologyDocument:
    """One ontology file that took part in a load: its path, IRIs and the IRIs it imports."""

    path: Path
    iri: str | None
    version_iri: str | None
    imports: tuple[str, ...]

    @property
    def graph_name(self) -> str:
        """Name of the named graph that holds this document's triples."""
        return self.path.as_uri()


@functools.lru_cache(maxsize=None)
def query_text(name: str) -> str:
    """Text of the shipped SPARQL query ``kbrec/queries/<name>.rq``."""
    path = queries_dir() / f"{name}.rq"
    if not path.is_file():
        available = ", ".join(sorted(p.stem for p in queries_dir().glob("*.rq")))
        raise ValueError(f"No query {name!r}; available: {available}")
    return path.read_text(encoding="utf-8")


class _IllTypedLiteralFilter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return "Failed to convert Literal lexical form" not in record.getMessage()


@contextlib.contextmanager
def quiet_ill_typed_literals() -> Iterator[None]:
    """Silence rdflib's traceback for ill-typed literals (``"big"^^xsd:decimal``) while kbrec reports them itself."""
    logger, flt = logging.getLogger("rdflib.term"), _IllTypedLiteralFilter()
    logger.addFilter(flt)
    try:
        yield
    finally:
        logger.removeFilter(flt)


def _python_value(term: object) -> object:
    # Plain Python values, so that layers above kb never see an RDF library type.
    if term is None:
        return None
    if isinstance(term, URIRef):
        return str(term)
    if isinstance(term, BNode):
        return f"_:{term}"
    if isinstance(term, Literal):
        if term.ill_typed:
            return str(term)
        value = term.toPython()
        if isinstance(value, Decimal):
            return float(value)
        return value if isinstance(value, (bool, int, float, str)) else str(term)
    return str(term)


class KnowledgeBase:
    """An ontology and everything it imports, one named graph per file, queried as their union.

    Parameters
    ----------
    dataset : rdflib.Dataset
        Dataset over an Oxigraph store whose default graph is the union of the named graphs.
    documents : tuple of OntologyDocument
        The loaded files, the one asked for first.
    oxigraph : pyoxigraph.Store, optional
        The Oxigraph store under ``dataset``, for N-Triples exactly as the files wrote each literal.
    """

    def __init__(self, dataset: Dataset, documents: tuple[OntologyDocument, ...], *, oxigraph: ox.Store | None = None) -> None:
        self.dataset = dataset
        self.documents = documents
        self.oxigraph = oxigraph

    @property
    def root(self) -> OntologyDocument:
        """The document that was asked for (the others are its imports)."""
        return self.documents[0]

    def __len__(self) -> int:
        return len(self.dataset)

    def query(self, name_or_text: str, **bindings: str) -> list[Row]:
        """Run a shipped query by name (or a SELECT text) with IRIs bound to variables; rows of plain Python values.

        Bound values are passed as SPARQL substitutions, never pasted into the query text.
        """
        text = query_text(name_or_text) if "\n" not in name_or_text and " " not in name_or_text else name_or_text
        init = {key: URIRef(value) for key, value in bindings.items()}
        for key, value in init.items():
            try:
                ox.NamedNode(str(value))
            except ValueError:
                raise ValueError(f"query binding {key}={str(value)!r} is not a valid IRI") from None
        with quiet_ill_typed_literals():
            result = self.dataset.query(text, initBindings=init)
            names = [str(v) for v in result.vars]
            return [{n: _python_value(row[i]) for i, n in enumerate(names)} for row in result]

    def document_of(self, iri: str) -> OntologyDocument | None:
        """The document that describes ``iri`` (has a triple with it as subject), the asked-for one first."""
        subject = URIRef(iri)
        for doc in self.documents:
            if (subject, None, None) in self.dataset.graph(URIRef(doc.graph_name)):
                return doc
        return None

    def label(self, iri: str) -> str | None:
        """The English (or untagged) ``rdfs:label`` of an IRI, if any document gives one."""
        rows = self.query("label", subject=iri)
        return str(rows[0]["label"]) if rows else None

    def union_graph(self) -> Graph:
        """A plain in-memory rdflib copy of all triples (for tools that walk triples one by one, such as pySHACL)."""
        graph = Graph()
        with quiet_ill_typed_literals():
            for s, p, o, _ in self.dataset.quads((None, None, None, None)):
                graph.add((s, p, o))
        return graph

    def document_ntriples(self, doc: OntologyDocument, *, without: tuple[str, ...] = ()) -> bytes:
        """One document's triples as N-Triples, leaving out those whose predicate is in ``without``.

        From Oxigraph, literals keep the lexical form the file gave them (rdflib's serialiser writes ``"INF"`` as
        ``"inf"`` and a decimal beyond the float range as ``"inf"``).
        """
        if self.oxigraph is None:
            graph = self.document_graph(doc)
            for predicate in without:
                graph.remove((None, URIRef(predicate), None))
            return graph.serialize(format="nt", encoding="utf-8")
        skip = {ox.NamedNode(p) for p in without}
        quads = self.oxigraph.quads_for_pattern(None, None, None, ox.NamedNode(doc.graph_name))
        return ox.serialize((q.triple for q in quads if q.predicate not in skip), format=ox.RdfFormat.N_TRIPLES)

    def document_graph(self, doc: OntologyDocument) -> Graph:
        """A plain in-memory copy of one document's triples."""
        graph = Graph()
        for triple in self.dataset.graph(URIRef(doc.graph_name)):
            graph.add(triple)
        return graph


_EXTERNAL = "it declares external entities"


def _xml_problem(path: Path) -> str | None:
    """Why ``path`` is not well-formed XML, or None.

    expat judges before Oxigraph parses the RDF: Oxigraph's RDF/XML parser accepts a document cut off after any
    complete element (a truncated file loses its axioms silently) and expands nested entities without limit (the
    "billion laughs" document exhausts memory). expat (2.4 and later) stops entity amplification, and resolves no
    external entity or DTD, so nothing is read from disk or the network.
    """
    parser = expat.ParserCreate()
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    external: list[str] = []

    def entity(name: str, is_parameter: bool, value: str | None, base: str | None, system: str | None,
               public: str | None, notation: str | None) -> None:
        if system is not None or public is not None:
            external.append(f"{'%' if is_parameter else '&'}{name}; -> {system or public}")

    parser.EntityDeclHandler = entity
    try:
        with open(path, "rb") as fh:
            parser.ParseFile(fh)
    except expat.ExpatError as exc:
        where = f"line {exc.lineno}, column {exc.offset + 1}: {expat.ErrorString(exc.code)}"
        cut = exc.code in (expat.errors.codes[expat.errors.XML_ERROR_NO_ELEMENTS],
                           expat.errors.codes[expat.errors.XML_ERROR_UNCLOSED_TOKEN])
        return f"{where}; the file is truncated" if cut else where
    if external:
        return (f"{_EXTERNAL} ({', '.join(external)}), which kbrec never reads: they could pull in "
                "local files or fetch URLs. Remove them from the DOCTYPE (Protégé writes none)")
    return None


def _parse_document(dataset: Dataset, path: Path) -> OntologyDocument:
    if not path.is_file():
        raise OntologyLoadError(str(path), "no such file; check the path (shipped domains: office, home, tabletop)")
    problem = _xml_problem(path)
    if problem and problem.startswith(_EXTERNAL):
        raise OntologyLoadError(str(path), f"refused: {problem}")
    if problem:
        raise OntologyLoadError(str(path), f"not well-formed RDF/XML: {problem}. Open it in Protégé or an XML editor to find "
                                "the broken element")
    graph = dataset.graph(URIRef(path.as_uri()))
    try:
        graph.parse(path, format="ox-xml")
    except SyntaxError as exc:
        raise OntologyLoadError(str(path), f"not well-formed RDF/XML: {exc}. Open it in Protégé or an XML editor to find the broken element") from None
    except (UnicodeDecodeError, ValueError, OSError) as exc:
        raise OntologyLoadError(str(path), f"cannot be read as RDF/XML: {exc}") from None
    heads = [s for s in graph.subjects(RDF.type, OWL.Ontology) if isinstance(s, URIRef)]
    if len(heads) > 1:
        raise OntologyLoadError(str(path), f"declares {len(heads)} owl:Ontology headers ({', '.join(sorted(heads))}); keep one per file")
    head = heads[0] if heads else None
    version = graph.value(head, OWL.versionIRI) if head is not None else None
    imports = tuple(sorted(str(o) for o in graph.objects(head, OWL.imports))) if head is not None else ()
    return OntologyDocument(path, str(head) if head else None, str(version) if version else None, imports)


def load_ontology(path: str | Path) -> KnowledgeBase:
    """Load an ontology file and, transitively, its ``owl:imports`` into one Oxigraph-backed dataset.

    Imports resolve through ``catalog-v001.xml`` next to the importing file (as in Protégé), then through the
    other ``.owl`` files of that folder whose ontology IRI matches; nothing is fetched from the network.

    Raises
    ------
    OntologyLoadError
        The file is missing or not RDF/XML, or an import does not resolve to a local file.
    """
    oxigraph = ox.Store()
    dataset = Dataset(store=OxigraphStore(store=oxigraph), default_union=True)
    root = Path(path).resolve()
    documents: list[OntologyDocument] = []
    loaded: dict[str, OntologyDocument] = {}
    pending: list[tuple[Path, tuple[str, ...]]] = [(root, ())]
    while pending:
        file, chain = pending.pop(0)
        doc = _parse_document(dataset, file)
        documents.append(doc)
        if doc.iri:
            loaded[doc.iri] = doc
            if doc.version_iri:
                loaded[doc.version_iri] = doc
        here = doc.iri or file.as_uri()
        for iri in doc.imports:
            if iri in chain or iri == here:
                cycle = " -> ".join((*chain, here, iri))
                raise OntologyLoadError(str(file), f"import cycle {cycle}; remove one of these owl:imports")
            if iri in loaded:
                continue
            target = _resolve_import(file, iri)
            if all(target != d.path for d in documents) and all(target != p for p, _ in pending):
                pending.append((target, (*chain, here)))
    return KnowledgeBase(dataset, tuple(documents), oxigraph=oxigraph)


def _resolve_import(importer: Path, iri: str) -> Path:
    folder = importer.parent
    target = read_catalog(folder).get(iri)
    if target is None:
        target = _scan_folder(folder).get(iri)
    if target is None:
        raise OntologyLoadError(
            str(importer),
            f"imports <{iri}>, which resolves to no local file: add <uri name=\"{iri}\" uri=\"FILE.owl\"/> to "
            f"{folder / CATALOG_NAME} (Protégé: File > Ontology libraries) or put that ontology's file next to this one",
        )
    if not target.is_file():
        raise OntologyLoadError(str(importer), f"imports <{iri}>, which {folder / CATALOG_NAME} maps to {target}, but that file does not exist")
    return target


@functools.lru_cache(maxsize=64)
def _scan_folder_cached(folder: Path, stamp: tuple[tuple[str, float], ...]) -> dict[str, Path]:
    """Ontology IRI (and version IRI) -> file, for the folder's ``.owl`` files. Only their headers matter, so they are
    read with Oxigraph's parser alone: no literal is converted, and a neighbour's ill-typed literal cannot print
    rdflib's traceback or fail the load."""
    rdf_type, ontology = ox.NamedNode(str(RDF.type)), ox.NamedNode(str(OWL.Ontology))
    version_iri = ox.NamedNode(str(OWL.versionIRI))
    mapping: dict[str, Path] = {}
    for name, _ in stamp:
        path = folder / name
        if _xml_problem(path):
            continue
        heads, versions = set(), []
        try:
            for triple in ox.parse(path=str(path), format=ox.RdfFormat.RDF_XML, lenient=True):
                if triple.predicate == rdf_type and triple.object == ontology:
                    heads.add(triple.subject)
                elif triple.predicate == version_iri:
                    versions.append((triple.subject, triple.object))
        except (SyntaxError, OSError, ValueError):  # a broken neighbour file only means it cannot resolve an import
            continue
        for head in heads:
            if isinstance(head, ox.NamedNode):
                mapping[head.value] = path
        for head, version in versions:
            if head in heads and isinstance(version, ox.NamedNode):
                mapping[version.value] = path
    return mapping


def _scan_folder(folder: Path) -> dict[str, Path]:
    stamp = tuple(sorted((p.name, p.stat().st_mtime) for p in folder.glob("*.owl")))
    return _scan_folder_cached(folder, stamp)
