"""The model card of a pathology-study generator, from its training run and its acceptance.

    python tools/pathology_card.py RUN_DIR --iteration N --generator models/pathology_<preset>/generator.pt \
        --acceptance <budget dir>/acceptance.log [--window 50] > models/pathology_<preset>/MODEL_CARD.md
    python tools/pathology_card.py outputs/experiments/pathology_finetune/train/crouch_seed0 --iteration 300 \
        --generator models/pathology_crouch/generator.pt \
        --acceptance outputs/experiments/pathology_finetune/budget/crouch_seed0_it300/acceptance.log

Every number comes from a file: the command from the run's ``.hydra/overrides.yaml``, the
iteration, control steps and source checkpoint from the export's metadata, the wall time from the
csv logger's ``time/collect_s`` and ``time/learn_s`` up to N, the per-bin episode lengths and draw
probabilities over the last ``--window`` iterations up to N (as ``tools/training_summary.py``), and
the acceptance table from ``benchmarks/walker_acceptance.py``'s output (``tools/pathology_budget_probe.sh``
keeps it as ``acceptance.log``: one Python-literal row per sim, then one JSON line). Text a
person adds (what the acceptance means for this preset) goes below the generated part.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
from pathlib import Path

from omegaconf import OmegaConf

from exoplore.analysis.severity_bins import bin_table, severity_edges
from exoplore.apps.sweeps import read_scalars
from exoplore.learn.export import load_generator
from exoplore.pathology import make_pathology

REPO = Path(__file__).resolve().parents[1]


def repo_path(path: str | Path) -> str:
    """``path`` relative to the repository when it lies inside it (checkpoints store absolute ones)."""
    p = Path(path)
    return str(p.relative_to(REPO)) if p.is_absolute() and p.is_relative_to(REPO) else str(p)


def training_overrides(overrides: list[str]) -> list[str]:
    """The run's command line as a user retypes it: a ``resume=`` (a restart's own override: the
    run dir's newest checkpoint resumes without it) dropped, paths inside the repository relative."""
    out = []
    for item in overrides:
        key, _, value = item.partition("=")
        if key == "resume":
            continue
        inside = key == "init_from" and repo_path(value) != value  # an absolute path in the repository
        out.append(f"{key}=$PWD/{repo_path(value)}" if inside else item)
    return out


def acceptance_rows(path: Path) -> tuple[list[dict], dict]:
    """(one dict per sim, the summary) of walker_acceptance.py's output; rows are literals, never code."""
    lines = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    rows = [ast.literal_eval(ln) for ln in lines if ln.startswith("{'kind'")]
    return rows, json.loads(lines[-1])


def wall_seconds(scalars: dict, upto: int) -> tuple[float, float]:
    """Collect and learn seconds summed over iterations 1..upto (a resumed iteration counted once)."""
    out = []
    for name in ("time/collect_s", "time/learn_s"):
        per_it = {int(it): v for it, v in scalars.get(name, []) if it <= upto}
        out.append(sum(per_it.values()))
    return out[0], out[1]


def card(run: Path, iteration: int, generator: Path, acceptance: Path, window: int) -> str:
    gen = load_generator(generator)
    config = OmegaConf.load(run / ".hydra" / "config.yaml")
    overrides = [str(o) for o in OmegaConf.load(run / ".hydra" / "overrides.yaml")]
    preset, (low, high) = config.pathology.name, config.pathology.severity
    meta, source = gen.meta, gen.meta["init_from"]
    if int(meta["iteration"]) != iteration:
        raise SystemExit(f"--iteration {iteration} but {generator} was exported at {meta['iteration']}")
    scalars = read_scalars(run)
    collect, learn = wall_seconds(scalars, iteration)
    setup = make_pathology(OmegaConf.to_container(config.pathology))
    edges = severity_edges(config.pathology)
    bins = bin_table({k: v[v[:, 0] <= iteration] for k, v in scalars.items()}, edges, window)
    rows, summary = acceptance_rows(acceptance)
    sha = hashlib.sha256(generator.read_bytes()).hexdigest()
    reward = OmegaConf.select(config, "reward.terms.hei.name", default="hei")
    command = " ".join(["python train.py", *training_overrides(overrides), f"hydra.run.dir={repo_path(run)}"])
    lines = [
        f"# {generator.parent.name}: the pathology study's {preset} generator (GEMS exo, reward {reward})",
        "",
        f"A fine-tune of `{repo_path(source['path'])}` with `pathology={preset}` (severity drawn per "
        f"episode over [{low:g}, {high:g}] by the adaptive sampler), the pathology study's "
        "workstation form (docs/training.md sec. 9.2: one budget for every preset, a departure from "
        "the paper's training from scratch with four seeds).",
        "",
        "| item | value |",
        "|---|---|",
        f"| command | `{command}`; this export is its iteration {iteration} |",
        f"| started from | iteration {source['iteration']} ({int(source['frames']):,} control steps), "
        f"schedule clock {source['schedule_offset']} carried over |",
        f"| iterations | {iteration} |",
        f"| control steps | {int(meta['frames']):,} |",
        f"| training wall time | {collect + learn:,.0f} s of collect + learn "
        f"({collect:,.0f} + {learn:,.0f}) |",
        f"| files | `generator.pt` (sha256 {sha[:8]}...); `acceptance.json`; the training state at "
        f"{iteration}: `models/training/pathology/{generator.parent.name.removeprefix('pathology_')}/"
        f"ckpt_{iteration}.pt` |",
        "",
        f"**Per severity bin at the budget** (`python tools/training_summary.py {run} --upto {iteration} "
        f"--window {window}`; the sampler's moving average over the episodes that ended in the bin):",
        "",
        "| severity bin | "
        + " | ".join(f"{b['severity_low']:.3g}-{b['severity_high']:.3g}" for b in bins)
        + " |",
        "|---|" + "---|" * len(bins),
        f"| mean episode length, iterations {iteration - window + 1}-{iteration} | "
        + " | ".join(f"{b['episode_length_s']:.1f} s" for b in bins)
        + " |",
        "| draw probability | " + " | ".join(f"{b['probability']:.3f}" for b in bins) + " |",
        "",
        f"**Acceptance** (`python benchmarks/walker_acceptance.py --generator {generator}`: the "
        "reference gait, deterministic, no assist, exo on at kappa 0, five start phases per severity; "
        f"`acceptance.json`): {'accepted' if summary['accepted'] else '**not accepted**'}.",
        "",
        "| severity | walks 20 s (of 5 start phases) | speed of those that walk | the others |",
        "|---|---|---|---|",
    ]
    for severity in sorted({r["severity"] for r in rows}, key=lambda v: abs(v - setup.preset.neutral)):
        sims = [r for r in rows if r["severity"] == severity]
        ok, bad = [r for r in sims if r["walked"]], [r for r in sims if not r["walked"]]
        speeds = f"{min(r['speed'] for r in ok):.2f}-{max(r['speed'] for r in ok):.2f} m/s" if ok else "-"
        others = (
            f"fall in {min(r['up_s'] for r in bad):.1f}-{max(r['up_s'] for r in bad):.1f} s (phases "
            + ", ".join(f"{r['phase0']:g}" for r in bad)
            + ")"
            if bad
            else "-"
        )
        lines.append(f"| {severity:g} | {len(ok)} | {speeds} | {others} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--iteration", type=int, required=True, help="the budget (the export's iteration)")
    parser.add_argument("--generator", type=Path, required=True, help="the shipped export")
    parser.add_argument("--acceptance", type=Path, required=True, help="walker_acceptance.py's output")
    parser.add_argument("--window", type=int, default=50, help="iterations per bin mean (default 50)")
    args = parser.parse_args()
    for name in ("run_dir", "generator", "acceptance"):
        if not getattr(args, name).exists():
            raise SystemExit(f"{name}={str(getattr(args, name))!r} does not exist")
    print(card(args.run_dir, args.iteration, args.generator, args.acceptance, args.window), end="")


if __name__ == "__main__":
    main()
