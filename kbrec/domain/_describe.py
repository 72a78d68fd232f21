"""A plain-text account of a domain model, as ``kbrec domain`` prints it."""

from __future__ import annotations

from kbrec.domain._model import DomainModel, local_name

__all__ = ["describe"]


def describe(model: DomainModel) -> str:
    """Human-readable summary: header, qualitative table, classes with typical values and relations, features."""
    qv = {q.iri: q for q in model.qualitative_values}
    units = {p.iri: p.unit for p in model.properties}
    lines = [
        f"Domain {model.name}: {model.label}",
        f"  ontology     {model.ontology_iri}  (version {model.version_iri or '-'}; {model.version_info or 'no versionInfo'})",
        f"  source       {model.source}",
        f"  primitives   {model.primitive_kind}; context range {model.context_range:g} m; contact tolerance {model.contact_tolerance:g} m"
        + (f"; scene extent {model.scene_extent:g} m" if model.scene_extent else ""),
    ]
    if model.support_class:
        lines.append(f"  support      {model.support_class.name}")
    lines += ["", "Qualitative values (occurrence / relation probability, deviation factor):"]
    lines += [f"  {q.name:<9} {q.occurrence_probability:5.2f} {q.relation_probability:5.2f} {q.deviation_factor:5.2f}" for q in model.qualitative_values]
    recognisable = model.recognisable_classes
    lines += ["", f"Classes ({len(recognisable)} recognisable):"]
    for c in recognisable + ((model.support_class,) if model.support_class else ()):
        occ = f"occurs {qv[c.occurrence].name} (p={c.occurrence_probability:g})" if c.occurrence else "support"
        count = f", up to {c.max_instances} (each further p={c.repetition_probability:g})" if c.max_instances > 1 else ""
        parents = ", ".join(local_name(p) for p in c.parents)
        lines.append(f"  {c.name} ⊑ {parents}: {occ}{count}")
        for tv in model.typical_values_of(c.iri).values():
            unit = units.get(tv.property_iri, "")
            lines.append(f"      {tv.property_name:<30} {tv.mean:g} ± {tv.std:.3g} {unit}  ({qv[tv.variability].name})")
        for r in (r for r in model.relations if r.subject_iri == c.iri):
            lines.append(f"      {r.property_name} {local_name(r.object_iri):<24} p={r.probability:g} ({qv[r.frequency].name})")
    lines += ["", "Features:"]
    for f in model.features:
        how = local_name(f.computation) if f.computation else f"measured ({local_name(f.property_iri or '') or 'given in scene files'})"
        lines.append(f"  {f.notation:<4} {f.kind:<8} {f.name:<32} {f.unit:<4} {how}")
    lines += ["", "Feature sets:"]
    by_iri = {f.iri: f for f in model.features}
    for s in model.feature_sets:
        mark = " (default)" if s.iri == model.default_feature_set else ""
        lines.append(f"  {s.notation:<4} {s.name}{mark}: " + ", ".join(by_iri[i].notation for i in s.features))
    return "\n".join(lines)
