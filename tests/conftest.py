"""Shared fixtures: the shipped ontologies, and copies of them mutated into bad input."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from kbrec._resources import SHIPPED_DOMAINS, ontologies_dir
from kbrec.kb import java_available

ONTOLOGIES = ontologies_dir()
ALL_FILES = ("core", *SHIPPED_DOMAINS)

requires_java = pytest.mark.skipif(not java_available(), reason="HermiT needs a Java runtime")


@pytest.fixture
def mutated(tmp_path: Path) -> Callable[..., Path]:
    """Copy a shipped ontology (with core.owl and the catalog) into tmp_path, applying text replacements.

    ``mutated("office", ("old", "new"), ...)`` returns the path of the changed office.owl. Each replacement must
    match, so that a test never passes because its mutation silently did nothing.
    """

    def make(domain: str, *replacements: tuple[str, str], count: int = 1, name: str | None = None) -> Path:
        for f in ("core.owl", "catalog-v001.xml"):
            shutil.copy(ONTOLOGIES / f, tmp_path / f)
        text = (ONTOLOGIES / f"{domain}.owl").read_text(encoding="utf-8")
        for old, new in replacements:
            assert old in text, f"mutation target not found: {old!r}"
            text = text.replace(old, new, count if count > 0 else -1)
        target = tmp_path / (name or f"{domain}.owl")
        target.write_text(text, encoding="utf-8")
        return target

    return make
