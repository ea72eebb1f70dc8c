"""The generators shipped in models/: they load, the healthy one is rollout.py's default, and each
matches its card."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from exoplore.learn.checkpoint import read_checkpoint
from exoplore.learn.export import load_generator

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models" / "healthy_noexo"
GEMS = ROOT / "models" / "healthy_gems"


def test_shipped_generator_is_the_rollout_default_and_loads():
    default = OmegaConf.load(ROOT / "conf" / "rollout.yaml").generator
    assert (ROOT / default).resolve() == (MODEL / "generator.pt").resolve()
    gen = load_generator(MODEL / "generator.pt")
    cfg = OmegaConf.create(gen.meta["config"])
    assert cfg.experiment_name == "workstation" and not cfg.exo.enabled
    assert gen.obs_dim == 409 and gen.act_dim == 26
    action = gen.policy(torch.zeros(3, gen.obs_dim))
    assert action.shape == (3, 26) and torch.isfinite(action).all()


def card_numbers(model: Path) -> set[int]:
    return {int(x.replace(",", "")) for x in re.findall(r"\d[\d,]*", (model / "MODEL_CARD.md").read_text())}


def test_model_card_states_the_export_it_describes():
    """The card's iteration and control-step count are the export's own (no stale card)."""
    gen = load_generator(MODEL / "generator.pt")
    numbers = card_numbers(MODEL)
    assert int(gen.meta["iteration"]) in numbers and int(gen.meta["frames"]) in numbers
    metrics = json.loads((MODEL / "acceptance.json").read_text())
    assert metrics["iteration"] == gen.meta["iteration"]


def test_exo_generator_is_the_fine_tuned_walker_and_matches_its_card():
    gen = load_generator(GEMS / "generator.pt")
    cfg = OmegaConf.create(gen.meta["config"])
    assert cfg.exo.enabled and cfg.assist.name == "none" and list(cfg.exo.kappa) == [0.0, 21.0]
    assert gen.obs_dim == 409 and gen.act_dim == 26
    source = gen.meta["init_from"]  # the healthy walker's checkpoint it started from
    numbers = card_numbers(GEMS)
    for value in (gen.meta["iteration"], gen.meta["frames"], source["iteration"], source["frames"]):
        assert int(value) in numbers, value


@pytest.mark.parametrize("model", [MODEL, GEMS], ids=lambda p: p.name)
def test_resume_checkpoint_continues_the_export(model):
    if not any((model / "resume").glob("ckpt_*.pt")):
        pytest.skip(f"{model.name}: no resume checkpoint shipped")
    (ckpt,) = sorted((model / "resume").glob("ckpt_*.pt"))  # one, replaced at each export
    state, step = read_checkpoint(ckpt)
    gen = load_generator(model / "generator.pt")
    assert step == gen.meta["iteration"] == state["iteration"]
    assert state["frames"] == gen.meta["frames"]


# The HEI ablation (docs/training.md sec. 9.1): one exo generator per HEI reward, the same walker
# and budget; the r_HEI arm is healthy_gems, its training state beside it, the others' in models/training.
ABLATION = {"healthy_gems": "hei", "ablation_assist": "assist", "ablation_none": "none"}


@pytest.mark.parametrize("name", sorted(ABLATION))
def test_hei_ablation_arms_share_walker_and_budget_and_match_their_cards(name):
    gen = load_generator(ROOT / "models" / name / "generator.pt")
    reference = load_generator(GEMS / "generator.pt")
    cfg = OmegaConf.create(gen.meta["config"])
    assert cfg.reward.terms.hei.name == ABLATION[name] and cfg.exo.enabled and cfg.assist.name == "none"
    for key in ("iteration", "frames", "init_from"):  # same starting walker, same budget
        assert gen.meta[key] == reference.meta[key], key
    numbers = card_numbers(ROOT / "models" / name)
    assert int(gen.meta["iteration"]) in numbers and int(gen.meta["frames"]) in numbers
    states = ROOT / "models" / "training" / "hei_ablation"
    state_dir = GEMS / "resume" if name == "healthy_gems" else states / ABLATION[name]
    (ckpt,) = state_dir.glob("ckpt_*.pt")
    state, step = read_checkpoint(ckpt)
    assert step == gen.meta["iteration"] and state["frames"] == gen.meta["frames"]
    # the export is that checkpoint's policy: every PoseNet weight equal
    actor = {k.removeprefix("module.0.module."): v for k, v in state["actor"].items()}
    head = {k.removeprefix("head."): v for k, v in gen.state_dict().items() if k.startswith("head.")}
    assert head and set(head) <= set(actor)
    assert all(torch.equal(head[k], actor[k]) for k in head)


SHIPPED = sorted((ROOT / "models").rglob("*.pt"))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT / "models")))
def test_every_shipped_file_stores_its_config_under_todays_keys(path):
    """A stored config with a key the schema lacks would be refused at load or resume: every
    file in models/ composes under today's schema as stored, and says how its MCN ran."""
    from exoplore.config import train_config

    if path.name == "generator.pt":
        stored = torch.load(path, map_location="cpu", weights_only=True)["meta"]["config"]
    else:
        stored = read_checkpoint(path)[0]["config"]
    assert "mirror_mcn" in OmegaConf.create(stored).env  # trained before it was the default: false
    train_config(stored)


# The pathology study (docs/training.md sec. 9.2): one fine-tune of healthy_gems per preset, the
# same budget each; the training state at the budget beside it in models/training/pathology.
PATHOLOGY = sorted((ROOT / "models").glob("pathology_*"))


def test_the_pathology_study_ships_generators():
    assert PATHOLOGY, "no models/pathology_* generator"


@pytest.mark.parametrize("model", PATHOLOGY, ids=lambda p: p.name)
def test_pathology_generators_share_source_and_budget_and_match_their_cards(model):
    gen = load_generator(model / "generator.pt")
    cfg = OmegaConf.create(gen.meta["config"])
    preset = model.name.removeprefix("pathology_").removesuffix("_nohei")
    assert cfg.pathology.name == preset and cfg.pathology.sampling == "adaptive"
    assert cfg.exo.enabled and cfg.assist.name == "none"
    assert cfg.reward.terms.hei.name == ("none" if model.name.endswith("_nohei") else "hei")
    source = read_checkpoint(GEMS / "resume" / "ckpt_450.pt")[0]  # all start from the r_HEI generator
    assert gen.meta["init_from"]["iteration"] == source["iteration"]
    assert gen.meta["init_from"]["frames"] == source["frames"]
    first = load_generator(PATHOLOGY[0] / "generator.pt")
    assert gen.meta["iteration"] == first.meta["iteration"]  # one budget for every preset
    numbers = card_numbers(model)
    assert int(gen.meta["iteration"]) in numbers and int(gen.meta["frames"]) in numbers
    states = ROOT / "models" / "training" / "pathology"
    (ckpt,) = (states / model.name.removeprefix("pathology_")).glob("*.pt")
    state, step = read_checkpoint(ckpt)
    assert step == gen.meta["iteration"] and state["frames"] == gen.meta["frames"]
    acceptance = json.loads((model / "acceptance.json").read_text())
    assert acceptance["iteration"] == gen.meta["iteration"]
    assert sorted(map(float, acceptance["walking_per_severity"])) == sorted(
        {float(cfg.pathology.severity[0]), float(cfg.pathology.severity[1]), sum(cfg.pathology.severity) / 2}
    )
