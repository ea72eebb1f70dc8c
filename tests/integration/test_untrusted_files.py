"""A generator, checkpoint or dataset manifest is data: nothing in it is imported or called.

The proof of the attack: a generator whose stored training config puts Hydra ``_target_``
entries in ``mee`` (``pathlib.Path.write_text`` writing a module, then importing it) ran that
code when an app composed the stored groups. Here every variant (``_target_`` in any group,
nested ``_args_``, ``_partial_``, a resolver interpolation, a custom resolver) must stop with one
``error:`` line naming the file, with no file written and no module imported.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from exoplore.config import ConfigError
from exoplore.learn.export import load_generator
from exoplore.learn.resume import stored_config
from exoplore.optimize.dataset import MANIFEST, DatasetSpec, read_manifest
from exoplore.registry import read_stored_config

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "models" / "healthy_noexo" / "generator.pt"
EVIL = "evil_payload_mod"  # a module the attack would write and import
MARKER = "PWNED"  # written by that module, or by the custom resolver, if either ever runs
PARSER_MODULES = ("omegaconf", "antlr4", "yaml")  # what reading YAML may import lazily


def proof_mee() -> dict:
    """The issue's proof: write ``evil_payload_mod.py``, then import it through ``beta``."""
    source = f"open({MARKER!r}, 'w').write('ran')\n"
    path = {"_target_": "pathlib.Path", "_args_": [f"{EVIL}.py"]}
    return {
        "_target_": "exoplore.mee.AlphaBetaMEE",
        "alpha": {"_target_": "pathlib.Path.write_text", "_args_": [path, source]},
        "beta": {"_target_": f"{EVIL}.one"},
    }


def _set(tree: dict, key: str, value) -> None:
    *parents, last = key.split(".")
    for name in parents:
        tree = tree.setdefault(name, {})
    tree[last] = value


# (stored key, stored value, what the error names)
VARIANTS = {
    "proof": ("mee", proof_mee(), "mee._target_"),
    "reward_target": (
        "reward.terms.x",
        {"_target_": f"{EVIL}.Term", "weight": 1.0},
        "reward.terms.x._target_",
    ),
    "pathology_target": ("pathology", {"_target_": f"{EVIL}.preset"}, "pathology._target_"),
    "env_target": ("env.stride_ratio", {"_target_": "builtins.list"}, "env.stride_ratio._target_"),
    "nested_args": ("mee.alpha", {"_args_": [{"_target_": "os.getcwd"}]}, "mee.alpha._args_"),
    "partial": ("reward.terms.hei", {"name": "hei", "_partial_": True}, "reward.terms.hei._partial_"),
    "resolver": ("ppo.lr", "${oc.env:HOME}", "ppo.lr"),
    "custom_resolver": ("mee.alpha", "${evil_resolver:}", "mee.alpha"),
    "dynamic_resolver": ("mee.alpha", "${${x}:HOME}", "mee.alpha"),
    "escaped": ("mcn.lr", "\\${seed}", "mcn.lr"),
}


def crafted_config(key: str, value) -> str:
    cfg = OmegaConf.to_container(OmegaConf.create(torch.load(SHIPPED, weights_only=True)["meta"]["config"]))
    _set(cfg, key, value)
    return OmegaConf.to_yaml(OmegaConf.create(cfg))


def crafted_generator(path: Path, key: str, value) -> Path:
    payload = torch.load(SHIPPED, weights_only=True)
    payload["meta"] = {**payload["meta"], "config": crafted_config(key, value)}
    torch.save(payload, path)
    return path


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_a_stored_config_naming_code_is_refused_before_anything_runs(variant, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    key, value, named = VARIANTS[variant]
    stored, before = crafted_config(key, value), set(sys.modules)
    with pytest.raises(ConfigError) as err:
        read_stored_config(stored, "gen.pt")
    text = str(err.value)
    assert text.startswith("gen.pt stores a config with") and named in text and "\n" not in text
    assert all(m.startswith(PARSER_MODULES) for m in set(sys.modules) - before)
    assert list(tmp_path.iterdir()) == []


def test_key_references_are_resolved_and_registered_names_pass():
    text = read_stored_config(
        "seed: 3\nmee: {name: alpha_beta, alpha: 1.5}\nenv: {seed_copy: '${seed}'}\n", "f"
    )
    assert OmegaConf.create(text).env.seed_copy == 3


@pytest.mark.parametrize(
    "stored, why",
    [
        ("a: [1, 2", "not YAML"),
        ("- 1\n- 2\n", "ListConfig"),
        ({"a": torch.zeros(2)}, "Tensor"),
        (7, "type int"),
    ],
)
def test_a_stored_config_that_is_not_a_plain_mapping_is_one_line(stored, why):
    with pytest.raises(ConfigError, match=why) as err:
        read_stored_config(stored, "gen.pt")
    assert str(err.value).startswith("gen.pt stores a config")


def test_loading_the_proof_generator_names_the_file(tmp_path):
    path = crafted_generator(tmp_path / "evil.pt", *VARIANTS["proof"][:2])
    with pytest.raises(ValueError, match="names code: mee._target_") as err:
        load_generator(path)
    assert str(err.value).startswith(str(path))


def test_a_checkpoint_config_keeps_a_plugin_as_text_and_refuses_a_resolver():
    plugin = "reward:\n  terms:\n    mine: {_target_: tests.plugins.my_reward.MyTerm, weight: 0.5}\n"
    before = set(sys.modules)
    stored = stored_config(
        {"config": plugin}, "resume: ckpt_3.pt"
    )  # compared with the run's own, never built
    assert stored["reward"]["terms"]["mine"]["_target_"] == "tests.plugins.my_reward.MyTerm"
    assert set(sys.modules) == before
    with pytest.raises(ConfigError, match="resume: ckpt_3.pt stores a config with an interpolation"):
        stored_config({"config": "ppo: {lr: '${oc.env:HOME}'}\n"}, "resume: ckpt_3.pt")


def _manifest(tmp_path: Path, **change) -> Path:
    data = {**DatasetSpec(8).to_json(), **change}
    (tmp_path / MANIFEST).write_text(json.dumps(data))
    return tmp_path


@pytest.mark.parametrize(
    "change, named",
    [
        ({"method": "nosuch"}, "method='nosuch'"),
        ({"method": {"_target_": "os.getcwd"}}, "method._target_"),
        ({"n_samples": "8"}, "n_samples='8'"),
        ({"seed": 1.5}, "seed=1.5"),
        ({"bounds": {"kappa": ["0", "1"]}}, "bounds="),
        ({"warnings": [{"_target_": "os.getcwd"}]}, "warnings[0]._target_"),
    ],
)
def test_a_manifest_holds_plain_values_of_their_type(tmp_path, change, named):
    path = _manifest(tmp_path, **change)
    with pytest.raises(ValueError) as err:
        read_manifest(path)
    assert str(err.value).startswith(str(path / MANIFEST)) and named in str(err.value)


def test_a_manifest_that_is_not_json_names_the_file(tmp_path):
    (tmp_path / MANIFEST).write_text('{"format": "exoplore-cot-v1", "n_sam')
    with pytest.raises(ValueError, match=f"{tmp_path / MANIFEST} is not a dataset manifest"):
        read_manifest(tmp_path)


# ------------------------------------------------------------------------------ the apps, end to end
DRIVER = f"""
import json, sys
from omegaconf import OmegaConf
from tests.app_cases import run_case
OmegaConf.register_new_resolver("evil_resolver", lambda: open({MARKER!r}, "w").write("ran"))
cases_path, out_path = sys.argv[1:3]  # before the cases replace sys.argv
cases = json.load(open(cases_path))
results = [run_case(script, argv) for script, argv in cases]
loaded = sorted(m for m in sys.modules if m.startswith("evil"))
json.dump({{"results": results, "modules": loaded}}, open(out_path, "w"))
"""
APP_CASES = [  # (app, variant, settings that keep a case small if it ever stops failing)
    ("rollout", "proof", ["rollout.duration_s=0.5", "figures=false"]),
    ("rollout", "custom_resolver", ["rollout.duration_s=0.5", "figures=false"]),
    ("sample", "pathology_target", ["n_samples=2", "rollout.duration_s=0.5", "progress=false"]),
    ("pws", "nested_args", ["rollout.duration_s=0.5", "figures=false", "grid.stride_ratio=[1.0]"]),
]


def test_the_apps_run_no_code_from_a_crafted_generator(tmp_path):
    cases = []
    for i, (app, variant, small) in enumerate(APP_CASES):
        gen = crafted_generator(tmp_path / f"{variant}.pt", *VARIANTS[variant][:2])
        argv = [
            f"generator={gen}",
            "env.physics_threads=1",
            *small,
            f"hydra.run.dir={tmp_path / 'runs' / str(i)}",
        ]
        cases.append([str(ROOT / f"{app}.py"), argv])
    (tmp_path / "cases.json").write_text(json.dumps(cases))
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{tmp_path}", "OMP_NUM_THREADS": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    run = subprocess.run(
        [sys.executable, "-c", DRIVER, "cases.json", "out.json"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads((tmp_path / "out.json").read_text())
    for (app, variant, _), result in zip(APP_CASES, out["results"], strict=True):
        text = result["stdout"] + result["stderr"]
        lines = [ln for ln in text.splitlines() if ln.strip()]
        errors = [ln for ln in lines if ln.startswith("error: ")]
        assert result["code"] == 1 and len(lines) <= 3 and "Traceback" not in text, (app, text[-2000:])
        assert len(errors) == 1 and f"generator='{tmp_path / variant}.pt'" in errors[0], (app, text[-2000:])
    assert out["modules"] == []
    assert not (tmp_path / f"{EVIL}.py").exists() and not list(tmp_path.rglob(MARKER))
