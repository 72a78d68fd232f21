"""Feature maps: a scene file's own measured-feature names and scales, mapped onto the ontology's features.

A user's pipeline names and scales its measurements its own way (``hue_std`` in degrees where the ontology's
``colorHueVariation`` is a fraction of the hue circle). A feature map is a JSON object, one entry per feature name
of the file::

    {"hue_std": {"feature": "colorHueVariation", "scale": 0.002778},
     "volume_cm3": {"feature": "volume", "scale": 1e-6},
     "eigen_planarity": null}

An entry maps to a feature name (a string), or to ``feature`` with ``value * scale + offset`` (both optional), or
``null`` to drop the file's feature. Names the map does not mention pass through unchanged.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from kbrec._errors import KbrecError

__all__ = ["FeatureMap", "load_feature_map"]


@dataclass(frozen=True)
class FeatureMap:
    """Where each of a file's feature names goes: (ontology feature name, scale, offset), or None to drop it."""

    entries: dict[str, tuple[str, float, float] | None]

    def apply(self, features: dict[str, float]) -> dict[str, float]:
        out: dict[str, float] = {}
        for name, value in features.items():
            if name not in self.entries:
                out.setdefault(name, value)
                continue
            target = self.entries[name]
            if target is not None:
                feature, scale, offset = target
                out[feature] = value * scale + offset
        return out


def load_feature_map(path: str | Path) -> FeatureMap:
    """Read a feature map (see the module docstring); a bad one is an error naming the entry and the fix."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise KbrecError(f"{path}: cannot read the feature map ({exc}); it must be a JSON object such as "
                         '{"hue_std": {"feature": "colorHueVariation", "scale": 0.002778}, "eigen_planarity": null}') from None
    if not isinstance(data, dict):
        raise KbrecError(f"{path}: the feature map must be a JSON object from a file's feature names to entries")
    entries: dict[str, tuple[str, float, float] | None] = {}
    for name, entry in data.items():
        if entry is None:
            entries[name] = None
            continue
        if isinstance(entry, str):
            entry = {"feature": entry}
        if not isinstance(entry, dict) or set(entry) - {"feature", "scale", "offset"}:
            raise KbrecError(f"{path}: entry {name!r} must be a feature name, null, or an object with 'feature', "
                             "'scale' and 'offset'")
        feature = entry.get("feature", name)
        scale, offset = entry.get("scale", 1.0), entry.get("offset", 0.0)
        if not isinstance(feature, str) or not feature:
            raise KbrecError(f"{path}: entry {name!r}: 'feature' must be a feature name")
        for what, v in (("scale", scale), ("offset", offset)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise KbrecError(f"{path}: entry {name!r}: {what!r} must be a finite number, got {v!r}")
        entries[name] = (feature, float(scale), float(offset))
    return FeatureMap(entries)
