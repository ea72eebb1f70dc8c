"""No conf/ yaml value restates its schema's default: the dataclasses are the one place of every
schema-backed default (exoplore/config.py's module docstring says why).

The schema default of each key is read from the dataclasses themselves (their field defaults and
factories), not from a composed config; where a file lands is read from the primary configs'
defaults lists (``group: option``, a file's ``# @package`` header).
What a file may keep: values that differ from the schema (they are the option's identity),
interpolations (``${...}``), required markers (``???``), Hydra's own keys (``defaults``,
``hydra``), and everything in a free-form group (reward, mee, pathology, ...: no schema).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import yaml

from exoplore.apps.optimize import OptimizeAppConfig
from exoplore.apps.pws import PWSAppConfig
from exoplore.apps.report import ReportConfig
from exoplore.apps.rollout import RolloutAppConfig
from exoplore.apps.sample import SampleAppConfig
from exoplore.apps.study import StudyAppConfig
from exoplore.config import TrainConfig

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
SCHEMAS = {
    "train": TrainConfig,
    "rollout": RolloutAppConfig,
    "pws": PWSAppConfig,
    "sample": SampleAppConfig,
    "optimize": OptimizeAppConfig,
    "study": StudyAppConfig,
    "report": ReportConfig,
}
FREE = object()  # a node without a schema (an ``Any`` field): anything goes below it


def plain(value: Any) -> Any:
    """A default as plain data: a dataclass instance as a dict of its fields."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    return value


def schema_default(schema: type) -> dict[str, Any]:
    """Every field's default (its factory called), without instantiating ``schema`` itself (a
    root schema may have required ``???`` fields its checks refuse)."""
    out = {}
    for f in dataclasses.fields(schema):
        if f.default is not dataclasses.MISSING:
            out[f.name] = plain(f.default)
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = plain(f.default_factory())
    return out


def package_of(path: Path, group_package: str) -> str:
    """The package a group file merges into: its ``# @package`` header, else the group's."""
    for line in path.read_text().splitlines():
        if line.startswith("# @package"):
            package = line.split()[-1]
            return "" if package == "_global_" else package
    return group_package


def placements() -> list[tuple[Path, str, str]]:
    """(yaml file, primary config, package) for every schema-typed place a conf/ file merges into."""
    out = []
    for name in SCHEMAS:
        primary = CONF_DIR / f"{name}.yaml"
        out.append((primary, name, ""))
        for entry in yaml.safe_load(primary.read_text()).get("defaults", []):
            if isinstance(entry, dict):
                group = next(iter(entry)).split()[-1]  # "optional experiment" -> "experiment"
                files = sorted((CONF_DIR / group).glob("*.yaml"))
                out += [(p, name, package_of(p, group.replace("/", "."))) for p in files]
            else:  # the schema, _self_, hydra's own: a plain config file here would go unchecked
                assert entry in (f"{name}_schema", "_self_") or entry.startswith("hydra/"), entry
    return out


def node_at(tree: Any, package: str) -> Any:
    for key in filter(None, package.split(".")):
        tree = tree.get(key, FREE) if isinstance(tree, dict) else FREE
    return tree


def same(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=0.0, abs_tol=0.0)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


def leaves(node: dict, default: Any, prefix: str = ""):
    """(key, value, default) of each leaf of ``node`` that the schema types (``FREE``: none);
    a dict under a dict default is walked key by key, an empty dict or a list is one leaf."""
    for key, value in node.items():
        full = f"{prefix}{key}"
        below = default.get(key, FREE) if isinstance(default, dict) else FREE
        if below is None and isinstance(value, dict) and value:  # an Any field holding a mapping
            continue
        if isinstance(value, dict) and value and isinstance(below, dict):
            yield from leaves(value, below, f"{full}.")
        else:
            yield full, value, below


def kept(value: Any) -> bool:
    """Values a file keeps whatever the schema says: interpolations and required markers."""
    return isinstance(value, str) and ("${" in value or value == "???")


def redundant_leaves() -> list[str]:
    """``file: key = value`` for each conf/ leaf equal to its schema default."""
    found = set()
    for path, primary, package in placements():
        default = node_at(schema_default(SCHEMAS[primary]), package)
        if default is FREE or default is None:
            continue
        node = yaml.safe_load(path.read_text()) or {}
        node = {k: v for k, v in node.items() if k not in ("defaults", "hydra")}
        prefix = f"{package}." if package else ""
        for key, value, schema_value in leaves(node, default):
            if schema_value is not FREE and not kept(value) and same(value, schema_value):
                found.add(f"{path.relative_to(CONF_DIR)}: {prefix}{key} = {value!r}")
    return sorted(found)


def test_no_conf_leaf_restates_its_schema_default():
    assert redundant_leaves() == []


def test_the_check_sees_every_schema_typed_group():
    """The placements reach the typed groups, so an empty answer above is not a blind check."""
    placed = {(p.relative_to(CONF_DIR).parts[0], package) for p, _, package in placements()}
    for group in ("exo", "logger", "collector", "experiment"):
        assert any(g == group for g, _ in placed), group
    assert ("exo", "exo") in placed and ("experiment", "") in placed


def test_the_check_finds_a_restated_default(tmp_path, monkeypatch):
    conf = tmp_path / "conf"
    (conf / "exo").mkdir(parents=True)
    (conf / "train.yaml").write_text("defaults:\n  - train_schema\n  - exo: gems\n  - _self_\nseed: 0\n")
    (conf / "exo" / "gems.yaml").write_text("kappa: [0.0, 21.0]\ncontrol_hz: 200\n")
    monkeypatch.setattr(__import__(__name__, fromlist=["x"]), "CONF_DIR", conf)
    monkeypatch.setattr(__import__(__name__, fromlist=["x"]), "SCHEMAS", {"train": TrainConfig})
    assert redundant_leaves() == ["exo/gems.yaml: exo.kappa = [0.0, 21.0]", "train.yaml: seed = 0"]
