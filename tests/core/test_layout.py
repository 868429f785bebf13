"""The core and the planning package are domain-free: none of their modules imports a domain; the package, once imported, has every
domain's models registered (the registry is passive)."""
import ast

from nff_vision.core.registry import list_models

from ..paths import REPO


def imported_modules(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            yield "." * node.level + (node.module or "")


def test_no_core_module_imports_a_domain():
    core = sorted((REPO / "nff_vision" / "core").glob("*.py"))
    assert len(core) > 8
    bad = [(p.name, m) for p in core for m in imported_modules(p) if "domains" in m.split(".")]
    assert not bad, bad


def test_no_planning_module_imports_a_domain():
    planning = sorted((REPO / "nff_vision" / "planning").glob("*.py"))
    assert {p.name for p in planning} >= {"protocol.py", "rankers.py"}
    bad = [(p.name, m) for p in planning for m in imported_modules(p) if "domains" in m.split(".")]
    assert not bad, bad


def test_importing_the_library_registers_every_domains_models():
    assert {"nbody_nff", "iphyre_nff", "phyre_nff", "phyre_classifier", "interaction_network"} <= set(list_models())


def test_scripts_are_grouped_and_none_imports_another_or_patches_sys_path():
    scripts = sorted((REPO / "scripts").rglob("*.py"))
    assert {p.parent.name for p in scripts} >= {"bench", "results", "studies"}
    stems = {p.stem for p in scripts}
    bad = [(p.name, m) for p in scripts for m in imported_modules(p) if m.lstrip(".").split(".")[0] in stems]
    bad += [(p.name, "sys.path") for p in scripts if "sys.path" in p.read_text()]
    assert not bad, bad
