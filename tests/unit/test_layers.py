"""The package layers of exoplore import only downward (an AST walk, imports inside functions included).

Why: an upward import hidden inside a function is a package loop that only shows at run time;
this test names every such edge. Lowest first; a package may import its own layer only where
the layer is one package or the base modules, never a sibling package of layers 2 and 5.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2] / "exoplore"
LAYERS = (
    # base ("": exoplore/__init__.py)
    ("", "atomic", "constants", "tables", "config", "registry", "tracking"),
    ("sim",),
    ("mee", "pathology", "rewards"),
    ("envs",),
    ("learn",),
    ("rollout", "analysis"),
    ("optimize",),  # the maths only
    ("apps",),  # everything app-level
)
LAYER_OF = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}
BASE = 0


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def package_of(module: str) -> str:
    """``exoplore.apps.cli`` -> ``apps``; ``exoplore.config`` -> ``config``; ``exoplore`` -> ``""``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every exoplore import of ``path``, at any depth (functions, TYPE_CHECKING)."""
    module = module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against this module's package
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            names = [f"{base}.{alias.name}" for alias in node.names] if base == "exoplore" else [base]
            found += [(node.lineno, name) for name in names]
    return [(line, name) for line, name in found if name == "exoplore" or name.startswith("exoplore.")]


def violations() -> list[str]:
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        source = package_of(module_name(path))
        assert source in LAYER_OF, f"{path}: package {source!r} has no layer; add it to LAYERS"
        for line, target_module in imported_modules(path):
            target = package_of(target_module)
            if target == source:
                continue
            assert target in LAYER_OF, f"{path}:{line}: {target_module} is in no layer"
            upward = LAYER_OF[target] > LAYER_OF[source]
            sibling = LAYER_OF[target] == LAYER_OF[source] != BASE
            if upward or sibling:
                kind = "upward" if upward else "same-layer"
                bad.append(f"{path.relative_to(ROOT.parent)}:{line}: {kind} import of {target_module}")
    return bad


def test_every_package_has_a_layer():
    packages = {package_of(module_name(p)) for p in ROOT.rglob("*.py")}
    assert not packages - set(LAYER_OF), sorted(packages - set(LAYER_OF))


def test_layers_import_only_downward():
    bad = violations()
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)
