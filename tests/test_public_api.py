"""Every name a package lists in ``__all__`` can be imported from it."""

import importlib

import pytest

PACKAGES = ["kbrec", "kbrec.kb", "kbrec.domain", "kbrec.validation", "kbrec.geometry", "kbrec.scenes", "kbrec.features",
            "kbrec.writeback",
            "kbrec.anchoring", "kbrec.simulation",
            "kbrec.synth", "kbrec.recognizers", "kbrec.evaluation", "kbrec.perception", "kbrec.refinement",
            "kbrec.ros"]


@pytest.mark.parametrize("package", PACKAGES)
def test_all_names_import(package: str) -> None:
    module = importlib.import_module(package)
    assert module.__all__, f"{package} lists no public names"
    for name in module.__all__:
        assert getattr(module, name) is not None, f"{package}.{name} listed in __all__ but missing"


def test_domain_layer_imports_no_rdf_library() -> None:
    # STYLE rule 1: kbrec.domain's model derives from plain rows; only its builder talks to kbrec.kb.
    import ast
    from pathlib import Path

    import kbrec.domain

    for path in Path(kbrec.domain.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text())
        names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {(n.module or "").split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert not names & {"rdflib", "pyoxigraph", "oxrdflib", "owlready2", "pyshacl"}, path.name
