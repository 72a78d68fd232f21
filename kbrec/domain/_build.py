"""Derive the DomainModel from a knowledge base, only through the shipped SPARQL queries.

Every breach of the ontology pattern is collected and reported at once, each with the class or individual, the
property, what is wrong and how to fix it in Protégé.
"""

from __future__ import annotations

import math
import re
import sys
from collections import defaultdict
from pathlib import Path

from kbrec._errors import OntologyLoadError
from kbrec.domain._model import (
    DefinedClass,
    DomainModel,
    Feature,
    FeatureSet,
    NeighbourAffinity,
    ObjectClass,
    QualitativeValue,
    Relation,
    RelationProperty,
    Requirement,
    TypicalProperty,
    TypicalValue,
    ValueCorrelation,
    lineage,
    local_name,
)
from kbrec.kb import KBREC_NS, KnowledgeBase, load_ontology

__all__ = ["build_domain_model", "load_domain"]

_PRIMITIVES = {KBREC_NS + "planarPatch": "planarPatch", KBREC_NS + "orientedBox": "orientedBox"}
_SEGMENTATION_SCALE = (("voxelSize", "voxel_size"), ("planeDistance", "ransac_distance"), ("clusterDistance", "cluster_eps"))
"""The domain's segmentation scale: its kbrec property -> the segmentation parameter it sets."""
_HOWTO = "see README 'The ontology pattern'"
DEFAULT_CONTACT_TOLERANCE = 0.02  # metres; a geometric tolerance, used when a domain does not state its own
_SINGLE_CLASS_ANNOTATIONS = {"occurrence": "frequencyOfOccurrence", "repetition": "frequencyOfRepetition",
                             "maxInstances": "maxInstances", "shape": "hasShapeModel"}
"""Class annotations (classes query column -> core name) a class may state once."""
DEFAULT_CONTEXT_NEIGHBOURS = 24  # a bound on cost, not knowledge: used when a domain does not state its own


def _count(value: object) -> int:
    """A kbrec:sampleCount as an int (0 where absent or not a count)."""
    return int(value) if isinstance(value, int) and not isinstance(value, bool) and value > 0 else 0


def _is_number(value: object) -> bool:
    """A finite int or float: NaN, infinities and integers beyond the float range are not (``"1e400"^^xsd:double``)."""
    if isinstance(value, float):
        return math.isfinite(value)
    return isinstance(value, int) and not isinstance(value, bool) and abs(value) <= sys.float_info.max


_PLAIN_NUMBER = re.compile(r"-?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
"""A number as the shapes accept it (no '+1', '1_0' or 'inf', which Python's float() would take)."""


def _names_and_number(text: str, n_names: int) -> tuple[list[str], float]:
    """An annotation that reads ``name ... number`` (``n_names`` names): its words and the number, NaN where it
    does not read so."""
    parts = text.split()
    if len(parts) != n_names + 1 or not _PLAIN_NUMBER.fullmatch(parts[n_names]):
        return parts, math.nan
    return parts, float(parts[n_names])


class _Builder:
    def __init__(self, kb: KnowledgeBase) -> None:
        self.kb = kb
        self.problems: list[str] = []
        self._where: dict[str, str] = {}

    def where(self, iri: str) -> str:
        """``Name (file.owl)`` for messages; looked up once per IRI, as messages are built for every axiom."""
        if iri not in self._where:
            doc = self.kb.document_of(iri)
            self._where[iri] = f"{local_name(iri)} ({doc.path.name})" if doc else f"<{iri}>"
        return self._where[iri]

    def problem(self, text: str) -> None:
        self.problems.append(text)

    # ------------------------------------------------------------------ pieces
    def qualitative_values(self) -> dict[str, QualitativeValue]:
        table: dict[str, QualitativeValue] = {}
        for row in self.kb.query("qualitative_values"):
            iri = str(row["value"])
            numbers = {k: row[k] for k in ("occurrence", "relation", "deviation")}
            bad = [k for k, v in numbers.items() if not _is_number(v)]
            if bad:
                self.problem(f"qualitative value {self.where(iri)} lacks a numeric "
                             + ", ".join(f"kbrec:{_QV_PROPS[k]}" for k in bad) + "; give it a decimal value")
                continue
            if not all(0.0 <= float(numbers[k]) <= 1.0 for k in ("occurrence", "relation")) or float(numbers["deviation"]) < 0:
                self.problem(f"qualitative value {self.where(iri)}: probabilities must lie in [0, 1] and the deviation factor be >= 0")
                continue
            table[iri] = QualitativeValue(iri, str(row["label"] or local_name(iri)), int(row["rank"]) if _is_number(row["rank"]) else 0,
                                          float(numbers["occurrence"]), float(numbers["relation"]), float(numbers["deviation"]))
        if not table:
            self.problem("no kbrec:QualitativeValue individuals found; does the ontology import the kbrec core ontology?")
        return table

    def check_value(self, table: dict[str, QualitativeValue], value: object, what: str, annotation: str) -> QualitativeValue | None:
        known = ", ".join(q.name for q in sorted(table.values(), key=lambda q: q.rank))
        if value is None:
            self.problem(f"{what} has no kbrec:{annotation}; annotate it with one of {known} ({_HOWTO})")
            return None
        if str(value) not in table:
            self.problem(f"{what} has kbrec:{annotation} {local_name(str(value))!r}, which is not a qualitative value; use one of {known}")
            return None
        return table[str(value)]

    def domain_row(self) -> dict[str, object] | None:
        rows = self.kb.query("domains")
        if not rows:
            self.problem("no kbrec:Domain individual; add one with kbrec:primitiveKind, kbrec:contextRange, "
                         f"kbrec:defaultFeatureSet and kbrec:rootClass ({_HOWTO})")
            return None
        if len(rows) > 1:
            own = [r for r in rows if self.kb.document_of(str(r["domain"])) is self.kb.root]
            if len(own) != 1:
                names = ", ".join(self.where(str(r["domain"])) for r in rows)
                self.problem(f"{len(rows)} kbrec:Domain individuals ({names}); describe exactly one domain per ontology")
                return None
            rows = own
        row = rows[0]
        where = f"domain {self.where(str(row['domain']))}"
        if row["primitive"] not in _PRIMITIVES:
            self.problem(f"{where}: kbrec:primitiveKind must be kbrec:planarPatch or kbrec:orientedBox, got {row['primitive']!r}")
        if not _is_number(row["contextRange"]) or float(row["contextRange"]) <= 0:
            self.problem(f"{where}: kbrec:contextRange must be a positive number of metres, got {row['contextRange']!r}")
        k = row["contextNeighbours"]
        if k is not None and (not _is_number(k) or float(k) < 1 or float(k) != int(float(k))):
            self.problem(f"{where}: kbrec:contextNeighbours must be a whole number >= 1, got {k!r}")
        for key in ("rootClass", "defaultFeatureSet"):
            if row[key] is None:
                self.problem(f"{where}: missing kbrec:{key}")
        for key, minimum in (("sceneExtent", 0.0), ("contactTolerance", -1e-12), ("voxelSize", 0.0),
                             ("planeDistance", 0.0), ("clusterDistance", 0.0)):
            if row[key] is not None and (not _is_number(row[key]) or float(row[key]) <= minimum):
                self.problem(f"{where}: kbrec:{key} must be a positive number of metres, got {row[key]!r}")
        if row["splitConcaveParts"] is not None and not isinstance(row["splitConcaveParts"], bool):
            self.problem(f"{where}: kbrec:splitConcaveParts must be true or false (xsd:boolean), got {row['splitConcaveParts']!r}")
        if row["supportClass"] is None and row["sceneExtent"] is None:
            self.problem(f"{where}: a domain without kbrec:supportClass needs kbrec:sceneExtent (metres), the region "
                         "synthetic scenes scatter objects over")
        return row

    def properties(self) -> dict[str, TypicalProperty]:
        result = {}
        for row in self.kb.query("properties"):
            iri = str(row["property"])
            bounds = {}
            for key in ("deviationScale", "minimum", "maximum"):
                value = row[key]
                if value is not None and not _is_number(value):
                    self.problem(f"property {self.where(iri)}: annotation {key} must be a number, got {value!r}")
                    value = None
                bounds[key] = float(value) if value is not None else None
            result[iri] = TypicalProperty(iri, local_name(iri), str(row["label"] or local_name(iri)), str(row["unit"] or ""),
                                          bounds["deviationScale"], bounds["minimum"], bounds["maximum"], bool(row["logScale"]))
        return result

    def relation_properties(self) -> tuple[RelationProperty, ...]:
        rows = self.kb.query("relation_properties")
        out: dict[str, RelationProperty] = {}
        for row in rows:
            iri = str(row["property"])
            inverse = str(row["inverse"]) if row["inverse"] else None
            if iri not in out or (inverse and not out[iri].inverse):
                out[iri] = RelationProperty(iri, local_name(iri), str(row["label"] or local_name(iri)), inverse, bool(row["symmetric"]))
        return tuple(out.values())

    def defined_classes(self, known: set[str]) -> tuple[DefinedClass, ...]:
        """The defined classes whose base and required classes are classes of this domain; one base each."""
        grouped: dict[str, list[dict[str, object]]] = defaultdict(list)
        for row in self.kb.query("defined_classes"):
            grouped[str(row["class"])].append(row)
        out = []
        for iri, rows in grouped.items():
            bases = {str(r["base"]) for r in rows}
            if len(bases) != 1 or not bases <= known or not {str(r["filler"]) for r in rows} <= known:
                continue  # an intersection of named classes, or of classes outside the domain: not a rule on its objects
            needs = dict.fromkeys(Requirement(str(r["property"]), str(r["inverse"]), str(r["filler"]), str(r["description"]))
                                  for r in rows)
            out.append(DefinedClass(iri, local_name(iri), str(rows[0]["label"]), bases.pop(), tuple(needs)))
        return tuple(out)

    def classes(self, root: str, table: dict[str, QualitativeValue], recognise: bool) -> list[ObjectClass]:
        grouped: dict[str, dict[str, object]] = {}
        parents: dict[str, list[str]] = defaultdict(list)
        seen: dict[tuple[str, str], set[str]] = defaultdict(set)  # (class, annotation) -> the values stated
        for row in self.kb.query("classes", root=root):
            iri = str(row["class"])
            grouped.setdefault(iri, row)
            for key in _SINGLE_CLASS_ANNOTATIONS:
                if row[key] is not None:
                    seen[iri, key].add(str(row[key]))
            if row["parent"] and str(row["parent"]) not in parents[iri]:
                parents[iri].append(str(row["parent"]))
        if not grouped:
            self.problem(f"the root class <{root}> is not declared; declare it as an owl:Class")
        for cycle in _cycles({iri: [p for p in ps if p in grouped] for iri, ps in parents.items() if iri in grouped}):
            chain = " SubClassOf ".join(local_name(c) for c in (*cycle, cycle[0]))
            self.problem(f"class {self.where(cycle[0])} is its own superclass: {chain}. A cycle in the class hierarchy "
                         "makes its classes one class; remove one of these rdfs:subClassOf axioms")
        for (iri, key), values in seen.items():
            if len(values) > 1:
                shown = ", ".join(sorted(local_name(v) for v in values))
                self.problem(f"class {self.where(iri)} has {len(values)} kbrec:{_SINGLE_CLASS_ANNOTATIONS[key]} values "
                             f"({shown}); give it one (in Protégé: delete the others from the class's annotations)")
        out = []
        for iri, row in grouped.items():
            leaf = bool(row["isLeaf"]) and recognise and iri != root
            occurrence = None
            probability = 0.0
            max_instances = 1
            repetition = 0.0
            if leaf:
                q = self.check_value(table, row["occurrence"], f"class {self.where(iri)}", "frequencyOfOccurrence")
                if q:
                    occurrence, probability = q.iri, q.occurrence_probability
                if row["maxInstances"] is not None:
                    if not isinstance(row["maxInstances"], int) or isinstance(row["maxInstances"], bool) or row["maxInstances"] < 1:
                        self.problem(f"class {self.where(iri)}: kbrec:maxInstances must be a positive integer, got {row['maxInstances']!r}")
                    else:
                        max_instances = int(row["maxInstances"])
                repetition = probability
                if row["repetition"] is not None:
                    r = self.check_value(table, row["repetition"], f"class {self.where(iri)}", "frequencyOfRepetition")
                    repetition = r.occurrence_probability if r else 0.0
                # exact probabilities (kbrec refine) override the qualitative values
                occurs = self.exact(row["occurrenceProbability"], f"class {self.where(iri)}: kbrec:probabilityOfOccurrence", 0.0, 1.0)
                repeats = self.exact(row["repetitionProbability"], f"class {self.where(iri)}: kbrec:probabilityOfRepetition", 0.0, 1.0)
                probability = probability if occurs is None else occurs
                repetition = repetition if repeats is None else repeats
            out.append(ObjectClass(iri, local_name(iri), str(row["label"] or local_name(iri)),
                                   tuple(parents[iri]),
                                   str(row["comment"] or ""), leaf, occurrence, probability, max_instances, repetition,
                                   local_name(str(row["shape"])) if row["shape"] else "boxShape",
                                   _count(row["occurrenceSamples"]), _count(row["repetitionSamples"]),
                                   self.exact(row["occurrenceWeight"], f"class {self.where(iri)}: kbrec:weight", 0.0, math.inf) or 0.0,
                                   self.exact(row["repetitionWeight"], f"class {self.where(iri)}: kbrec:weight", 0.0, math.inf) or 0.0,
                                   row["small"] is True))
        return out

    def typical_values(self, known: set[str], props: dict[str, TypicalProperty], table: dict[str, QualitativeValue]) -> list[TypicalValue]:
        out = []
        rows = self.kb.query("typical_values")
        stated: dict[tuple[str, str], set[str]] = defaultdict(set)
        for row in rows:
            stated[str(row["class"]), str(row["property"])].add(str(row["value"]))
        for row in rows:
            cls, prop = str(row["class"]), str(row["property"])
            if cls not in known:
                continue
            what = f"typical value {local_name(prop)} of class {self.where(cls)}"
            if len(stated[cls, prop]) > 1:
                if str(row["value"]) == min(stated[cls, prop]):  # one problem per class and property
                    self.problem(f"class {self.where(cls)} has {len(stated[cls, prop])} typical values for "
                                 f"{local_name(prop)} ({', '.join(sorted(stated[cls, prop]))}); a class has one typical "
                                 "value per property. In Protégé: delete all but one of its SubClassOf hasValue axioms")
                continue
            value = row["value"]
            if not _is_number(value):
                kind = "a finite number" if isinstance(value, (int, float)) and not isinstance(value, bool) else "a number"
                shown = f"an integer of {len(str(value))} digits" if isinstance(value, int) and kind != "a number" else repr(value)
                self.problem(f"{what} is {shown}, not {kind}; write it as a decimal such as 0.7 (unit: {props[prop].unit or 'see the property'})")
                continue
            q = self.check_value(table, row["variability"], what, "variability")
            if q is None:
                continue
            mean = float(value)
            info = props[prop]
            if (info.minimum is not None and mean < info.minimum) or (info.maximum is not None and mean > info.maximum):
                lo = "-inf" if info.minimum is None else f"{info.minimum:g}"
                hi = "inf" if info.maximum is None else f"{info.maximum:g}"
                self.problem(f"{what} is {mean:g}, outside the property's plausible range [{lo}, {hi}] "
                             f"{info.unit or ''} (kbrec:minimumValue / kbrec:maximumValue in core.owl); check the "
                             "number and its unit")
                continue
            std, log_std = info.std(mean, q.deviation_factor), None
            exact = self.exact(row["standardDeviation"], f"{what}: kbrec:standardDeviation", 0.0, math.inf)
            gsd = self.exact(row["geometricStandardDeviation"], f"{what}: kbrec:geometricStandardDeviation", 1.0, math.inf)
            if exact is not None:
                std = exact
            if gsd is not None:
                if mean <= 0:
                    self.problem(f"{what}: a kbrec:geometricStandardDeviation needs a positive typical value, got {mean:g}")
                    continue
                std, log_std = mean * (gsd - 1.0), math.log(gsd)
            weight = self.exact(row["weight"], f"{what}: kbrec:weight", 0.0, math.inf)
            quantiles = self.quantiles(row["quantiles"], what, info)
            out.append(TypicalValue(cls, prop, mean, q.iri, std, log_std, _count(row["samples"]), weight or 0.0,
                                    quantiles))
        return out

    def quantiles(self, value: object, what: str, info: TypicalProperty) -> tuple[tuple[float, float], ...] | None:
        """``kbrec:quantiles`` "p:v p:v ...": probabilities rising inside (0, 1), values not falling and within the
        property's range (positive for a log-scale property)."""
        if value is None:
            return None
        try:
            pairs = tuple((float(a), float(b)) for a, b in (item.split(":") for item in str(value).split()))
        except ValueError:
            pairs = ()
        ps, vs = [p for p, _ in pairs], [v for _, v in pairs]
        lo = info.minimum if info.minimum is not None else -math.inf
        hi = info.maximum if info.maximum is not None else math.inf
        if (len(pairs) < 2 or not all(0.0 < p < 1.0 for p in ps) or any(b <= a for a, b in zip(ps, ps[1:]))
                or any(b < a for a, b in zip(vs, vs[1:])) or not all(lo <= v <= hi and math.isfinite(v) for v in vs)
                or (info.log_scale and vs[0] <= 0)):
            self.problem(f"{what}: kbrec:quantiles {str(value)!r} must be at least two probability:value pairs, the "
                         "probabilities rising inside (0, 1), the values not falling and within the property's range"
                         + (" (positive: a log-scale property)" if info.log_scale else "")
                         + ", e.g. '0.05:0.12 0.5:0.42 0.95:0.9'")
            return None
        return pairs

    def correlations(self, typical: list[TypicalValue], props: dict[str, TypicalProperty],
                     ancestors: dict[str, tuple[str, ...]]) -> list[ValueCorrelation]:
        """The classes' ``kbrec:valueCorrelation`` annotations, each naming two typical values the class has (its own
        or inherited) and a coefficient in [-1, 1]."""
        by_name = {local_name(iri): iri for iri in props}
        has: dict[str, set[str]] = defaultdict(set)
        for tv in typical:
            has[tv.class_iri].add(tv.property_iri)
        out, seen = [], set()
        for row in self.kb.query("value_correlations"):
            cls, text = str(row["class"]), str(row["text"])
            if cls not in ancestors:
                continue
            what = f"class {self.where(cls)}: kbrec:valueCorrelation {text!r}"
            parts, coefficient = _names_and_number(text, 2)
            if not -1.0 <= coefficient <= 1.0:
                self.problem(f"{what} must read 'property property coefficient' with a coefficient in [-1, 1], e.g. "
                             "'hasBiggestArea hasSize 0.62'")
                continue
            stated = {p for a in ancestors[cls] for p in has.get(a, ())}
            missing = [n for n in parts[:2] if by_name.get(n) not in stated]
            if missing or parts[0] == parts[1]:
                self.problem(f"{what} names {', '.join(missing) or 'one property twice'}: it must name two different "
                             "typical-value properties that the class has a typical value for")
                continue
            pair = (cls, *sorted(parts[:2]))
            if pair in seen:
                self.problem(f"{what}: the class states a correlation of {parts[0]} and {parts[1]} twice; keep one")
                continue
            seen.add(pair)
            weight = self.exact(row["weight"], f"{what}: kbrec:weight", 0.0, math.inf)
            out.append(ValueCorrelation(cls, by_name[parts[0]], by_name[parts[1]], coefficient, _count(row["samples"]),
                                        weight or 0.0))
        return out

    def affinities(self, classes: list[ObjectClass]) -> list[NeighbourAffinity]:
        """The classes' ``kbrec:neighbourAffinity`` annotations: each on a recognisable class, naming another (or the
        same) recognisable class and a finite log ratio, each pair stated once."""
        by_name = {c.name: c.iri for c in classes if c.recognisable}
        others = {c.iri for c in classes if not c.recognisable}
        out, seen = [], set()
        for row in self.kb.query("neighbour_affinities"):
            cls, text = str(row["class"]), str(row["text"])
            what = f"class {self.where(cls)}: kbrec:neighbourAffinity {text!r}"
            if cls in others:
                self.problem(f"{what}: affinities hold between the classes the domain recognises (its leaf classes), "
                             f"and {local_name(cls)} is not one; state it on each recognised subclass")
                continue
            if cls not in by_name.values():
                continue
            parts, affinity = _names_and_number(text, 1)
            if not math.isfinite(affinity):
                self.problem(f"{what} must read 'Class affinity' (another class's local name and a finite log ratio), "
                             "e.g. 'Sink 1.1'")
                continue
            other = by_name.get(parts[0])
            if other is None:
                self.problem(f"{what} names {parts[0]!r}, which is not a class the domain recognises; name one of "
                             f"{', '.join(sorted(by_name))}")
                continue
            pair = frozenset((cls, other))
            if pair in seen:
                self.problem(f"{what}: the affinity of {local_name(cls)} and {parts[0]} is stated twice (an affinity is "
                             "the same either way round); keep one")
                continue
            seen.add(pair)
            weight = self.exact(row["weight"], f"{what}: kbrec:weight", 0.0, math.inf)
            out.append(NeighbourAffinity(cls, other, affinity, _count(row["samples"]), weight or 0.0))
        return out

    def exact(self, value: object, what: str, lo: float, hi: float) -> float | None:
        """An exact number that kbrec refine writes beside a qualitative value, checked to lie in [lo, hi]."""
        if value is None:
            return None
        if not _is_number(value) or not lo <= float(value) <= hi:  # type: ignore[arg-type]
            self.problem(f"{what} must be a number in [{lo:g}, {hi:g}], got {value!r}")
            return None
        return float(value)  # type: ignore[arg-type]

    def relations(self, known: set[str], table: dict[str, QualitativeValue]) -> list[Relation]:
        out = []
        for row in self.kb.query("relations"):
            subject, prop, target = str(row["class"]), str(row["property"]), str(row["target"])
            if subject not in known:
                continue
            what = f"relation {local_name(subject)} {local_name(prop)} some {local_name(target)} of class {self.where(subject)}"
            if target not in known:
                self.problem(f"{what}: {local_name(target)} is not a class of this domain")
                continue
            q = self.check_value(table, row["frequency"], what, "frequency")
            exact = self.exact(row["probability"], f"{what}: kbrec:probabilityOfRelation", 0.0, 1.0)
            if q is not None:
                weight = self.exact(row["weight"], f"{what}: kbrec:weight", 0.0, math.inf)
                out.append(Relation(subject, prop, target, q.iri, q.relation_probability if exact is None else exact,
                                    _count(row["samples"]), weight or 0.0))
        return out

    def features(self) -> list[Feature]:
        computations = {str(r["computation"]): str(r["kind"]) for r in self.kb.query("computations")}
        factors: dict[str, list[tuple[str, int]]] = defaultdict(list)
        for r in self.kb.query("computation_factors"):
            factors[str(r["computation"])].append((str(r["property"]), int(r["power"])))
        out = []
        for row in self.kb.query("features"):
            iri = str(row["feature"])
            kind = "unary" if str(row["kind"]).endswith("UnaryFeature") else "pairwise"
            what = f"feature {self.where(iri)}"
            name = row["name"]
            if not isinstance(name, str) or not name:
                self.problem(f"{what} has no kbrec:featureName; give it the name its values carry in scene files")
                continue
            computation = str(row["computation"]) if row["computation"] else None
            measured = bool(row["measured"])
            if computation is None and not measured:
                self.problem(f"{what} has neither kbrec:computedBy nor kbrec:isMeasured true; say how its value is obtained")
                continue
            if computation is not None:
                wanted = KBREC_NS + ("UnaryComputation" if kind == "unary" else "PairwiseComputation")
                if computations.get(computation) != wanted:
                    known = ", ".join(sorted(local_name(c) for c, k in computations.items() if k == wanted))
                    self.problem(f"{what}: kbrec:computedBy {local_name(computation)!r} is not a {kind} computation kbrec implements; use one of {known}")
                    continue
            out.append(Feature(iri, name, kind, str(row["notation"] or name), str(row["label"] or name), computation, measured,
                               str(row["property"]) if row["property"] else None, str(row["unit"] or ""),
                               bool(row["logScale"]), tuple(factors.get(computation or "", ()))))
        seen: dict[tuple[str, str], str] = {}
        for f in out:
            key = (f.kind, f.name)
            if key in seen:
                self.problem(f"features {self.where(seen[key])} and {self.where(f.iri)} share the {f.kind} feature name {f.name!r}; names must be unique")
            seen[key] = f.iri
        return out

    def feature_sets(self, features: dict[str, Feature]) -> list[FeatureSet]:
        grouped: dict[str, list[dict[str, object]]] = defaultdict(list)
        for row in self.kb.query("feature_sets"):
            grouped[str(row["set"])].append(row)
        order = {"unary": 0, "pairwise": 1}
        out = []
        for iri, rows in grouped.items():
            members = []
            for row in rows:
                f = row["feature"]
                if f is None:
                    continue
                if str(f) not in features:
                    self.problem(f"feature set {self.where(iri)} includes {local_name(str(f))!r}, which is not a valid feature of this domain")
                    continue
                members.append(features[str(f)])
            members.sort(key=lambda m: (order[m.kind], m.notation, m.name))
            out.append(FeatureSet(iri, str(rows[0]["notation"] or local_name(iri)), str(rows[0]["label"] or local_name(iri)),
                                  tuple(m.iri for m in members)))
        return out


def _cycles(parents: dict[str, list[str]]) -> list[tuple[str, ...]]:
    """Cycles of the child -> parent graph, each once (as found from its smallest member), in sorted order."""
    remaining = {c: set(ps) for c, ps in parents.items()}
    found = []
    while True:
        # Classes with no parent left cannot be on a cycle: peel them (and then their children) off.
        changed = True
        while changed:
            changed = False
            for c in [c for c, ps in remaining.items() if not ps & remaining.keys()]:
                del remaining[c]
                changed = True
        if not remaining:
            return found
        # Every class left has a parent left, so walking up from one must come back to a class already met.
        path, node = [], min(remaining)
        while node not in path:
            path.append(node)
            node = min(remaining[node] & remaining.keys())
        cycle = path[path.index(node):]
        start = cycle.index(min(cycle))
        found.append(tuple(cycle[start:] + cycle[:start]))
        for c in cycle:
            del remaining[c]


_QV_PROPS = {"occurrence": "occurrenceProbability", "relation": "relationProbability", "deviation": "deviationFactor"}


def build_domain_model(kb: KnowledgeBase) -> DomainModel:
    """Derive the domain model of a loaded ontology.

    Raises
    ------
    OntologyLoadError
        Listing every breach of the ontology pattern found (unknown or missing qualitative values, typical values
        that are not numbers, features without a computation, feature sets naming unknown features, ...).
    """
    b = _Builder(kb)
    table = b.qualitative_values()
    props = b.properties()
    row = b.domain_row()
    source = str(kb.root.path)
    if row is None or b.problems:
        raise OntologyLoadError(source, b.problems)
    root = str(row["rootClass"])
    classes = b.classes(root, table, recognise=True)
    support = None
    if row["supportClass"]:
        found = b.classes(str(row["supportClass"]), table, recognise=False)
        support = next((c for c in found if c.iri == str(row["supportClass"])), None)
    if not any(c.recognisable for c in classes) and classes:
        b.problem(f"the root class {b.where(root)} has no subclasses to recognise")
    known = {c.iri for c in classes} | ({support.iri} if support else set())
    typical = b.typical_values(known, props, table)
    every = {c.iri: c for c in classes} | ({support.iri: support} if support else {})
    correlations = b.correlations(typical, props, {iri: lineage(iri, every) for iri in every})
    relations = b.relations(known, table)
    affinities = b.affinities(classes)
    features = {f.iri: f for f in b.features()}
    sets = b.feature_sets(features)
    default = str(row["defaultFeatureSet"])
    if sets and default not in {s.iri for s in sets}:
        b.problem(f"domain {b.where(str(row['domain']))}: kbrec:defaultFeatureSet {local_name(default)!r} is not a kbrec:FeatureSet")
    if b.problems:
        raise OntologyLoadError(source, b.problems)
    header = next((h for h in kb.query("ontologies") if h["ontology"] == kb.root.iri), {})
    return DomainModel(
        iri=str(row["domain"]), label=str(row["label"] or local_name(str(row["domain"]))), source=source,
        ontology_iri=kb.root.iri, version_iri=kb.root.version_iri,
        version_info=str(header["versionInfo"]) if header.get("versionInfo") else None,
        primitive_kind=_PRIMITIVES[str(row["primitive"])],  # type: ignore[arg-type]
        context_range=float(row["contextRange"]),  # type: ignore[arg-type]
        context_neighbours=(int(float(row["contextNeighbours"])) if row["contextNeighbours"] is not None  # type: ignore[arg-type]
                            else DEFAULT_CONTEXT_NEIGHBOURS),
        scene_extent=float(row["sceneExtent"]) if row["sceneExtent"] is not None else None,  # type: ignore[arg-type]
        contact_tolerance=float(row["contactTolerance"]) if row["contactTolerance"] is not None else DEFAULT_CONTACT_TOLERANCE,  # type: ignore[arg-type]
        segmentation_scale=tuple((name, float(row[key])) for key, name in _SEGMENTATION_SCALE  # type: ignore[arg-type]
                                 if row[key] is not None),
        split_concave_parts=row["splitConcaveParts"] is True,
        root_class=root, support_class=support, default_feature_set=default,
        classes=tuple(sorted(classes, key=lambda c: c.iri)), typical_values=tuple(typical), relations=tuple(relations),
        correlations=tuple(correlations), affinities=tuple(affinities),
        features=tuple(features.values()), feature_sets=tuple(sets),
        qualitative_values=tuple(sorted(table.values(), key=lambda q: q.rank)),
        properties=tuple(props.values()), relation_properties=b.relation_properties(),
        defined_classes=b.defined_classes({c.iri for c in classes}),
    )


def load_domain(path: str | Path) -> DomainModel:
    """Load an ontology file (with its imports) and derive its domain model in one call.

    Parameters
    ----------
    path : str or Path
        An ontology file, or the name of a shipped domain (``office``, ``home``, ``tabletop``).

    Examples
    --------
    >>> from kbrec import load_domain
    >>> load_domain("office").class_names
    ('ChairBackRest', 'ChairSeat', 'ComputerScreen', 'Floor', 'TableSide', 'TableTop', 'Wall')
    """
    from kbrec._resources import shipped_ontology

    return build_domain_model(load_ontology(shipped_ontology(path)))
