"""Every app on a table of bad inputs: exit code 1 (2 for usage), at most 3 output lines, one
``error: ...`` line naming the offending key or file, no traceback (exoplore/apps/cli.py).

The apps run as subprocesses: two, one per core, each running its apps' cases one after another
as separate runs would (tests/app_cases.py), so the module pays 2 imports of torch and the apps
instead of ~90; a few cases also run as processes of their own, to cover the interpreter's real
exit path. Every case carries small settings (the smoke preset, 4 samples, 1 epoch), so a check
that stops failing costs seconds, not a real run.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from exoplore.apps.cli import input_errors, work_errors
from exoplore.config import ConfigError

ROOT = Path(__file__).resolve().parents[2]
DRIVER = Path(__file__).resolve().parents[1] / "app_cases.py"
WORKERS = 3  # processes at once: 2 cores, and each spends part of its time reading files
# apps whose cases share one process: the eval apps import torchrl, the others torch and scipy
GROUPS = (("rollout", "sample", "pws", "report"), ("train", "study", "optimize"))
# Settings that keep a case small if its check ever stops failing (dropped when the case sets the key).
SMALL = {
    "train": ["experiment=smoke", "env.physics_threads=1", "logger=none"],
    "rollout": ["env.physics_threads=1", "rollout.duration_s=0.5", "figures=false", "video.enabled=false"],
    "pws": [
        "env.physics_threads=1",
        "rollout.duration_s=0.5",
        "figures=false",
        "grid.stride_ratio=[1.0]",
        "grid.cadence_ratio=[1.0]",
    ],
    "sample": ["n_samples=4", "env.physics_threads=1", "rollout.duration_s=0.5", "progress=false"],
    "optimize": [
        "surrogate.epochs=1",
        "optimizer.n_starts=1",
        "figure.lambda_grads=[]",
        "dataset.synthetic.n_samples=200",
    ],
    "study": ["surrogate.epochs=1", "optimizer.n_starts=1"],
    "report": ["figures=false"],
}
G = "generator={gen}"
SEV = "datasets={crouch: [{nan_sev}]}"
SYN = "dataset.path=synthetic"
ONE = "samples=[{stride_ratio: 1.0, cadence_ratio: 1.0, severity: 0.0}]"
CUDA = torch.cuda.is_available()  # surrogate.device=cuda is refused only where torch has no CUDA
# (app, arguments, what the error line must name, exit code); {name} = a file made by `files`
CASES = [
    ("train", ["foo=1"], "'foo'", 2),
    ("train", ["env.num_envs=abc"], "env.num_envs=abc", 2),
    ("train", ["env.num_envs=0"], "env.num_envs=0", 1),
    ("train", ["exo=bogus"], "exo/bogus", 2),
    ("train", ["experiment=nope"], "experiment='nope'", 2),
    ("train", ["seed=-1"], "seed=-1", 1),
    ("train", ["resume=/nonexistent"], "resume='/nonexistent'", 1),
    ("train", ["resume={empty}"], "resume='{empty}'", 1),
    ("train", ["exo.delay=[0,0.9]"], "exo.delay", 1),
    ("train", ["iterations=0"], "iterations=0", 1),
    ("train", ["hydra.run.dir={file}/run"], "hydra.run.dir", 1),
    ("train", ["--bogus-flag"], "--bogus-flag", 2),
    ("train", ["pathology=crouch", "pathology.severity=[0.1,1.0]"], "severity", 1),
    ("train", ["mee=nonexistent"], "mee/nonexistent", 2),
    ("train", ["ppo.lr=-1"], "ppo.lr", 1),
    ("train", ["env.physics_threads=0"], "env.physics_threads=0", 1),
    ("train", ["env.physics_threads=many"], "env.physics_threads='many'", 1),
    ("train", ["update_threads=-2"], "update_threads=-2", 1),
    ("train", ["env.num_envs=[1,2"], "env.num_envs", 2),
    ("train", ["mee.alpha=1,2"], "mee.alpha", 2),
    # non-finite and impossible values (issue 25): every float of a typed config is finite
    ("train", ["ppo.lr=inf"], "ppo.lr=inf", 1),
    ("train", ["mcn.lr=inf"], "mcn.lr=inf", 1),
    ("train", ["exo.kappa=[0,inf]"], "exo.kappa=[0.0, inf]", 1),
    ("train", ["mee.alpha=nan"], "mee.alpha=nan", 1),
    ("train", ["ppo.hidden=[]"], "ppo.hidden=[] is not allowed; allowed: a non-empty list", 1),
    ("train", ["mcn.hidden=[]"], "mcn.hidden=[]", 1),
    ("train", ["resume={fifo}"], "resume='{fifo}' is not a regular file or a directory", 1),
    ("train", ["init_from=/nonexistent"], "init_from='/nonexistent' does not exist", 1),
    ("train", ["init_from={empty}"], "init_from='{empty}' holds no ckpt_<step>.pt file", 1),
    ("train", ["init_from={garbage}"], "init_from='{garbage}' is not a valid checkpoint", 1),
    ("rollout", ["generator=???"], "generator", 2),
    ("rollout", ["generator=/nonexistent.pt"], "/nonexistent.pt", 1),
    ("rollout", ["generator={garbage}"], "{garbage}", 1),
    ("rollout", ["generator={other}"], "{other}", 1),
    ("rollout", [G, "kappa=5000"], "kappa=5000", 1),
    ("rollout", [G, "kappa=30"], "kappa=30", 1),
    ("rollout", [G, "delay=0.9"], "delay=0.9", 1),
    ("rollout", [G, "stride_ratio=5"], "stride_ratio=5", 1),
    ("rollout", [G, "cadence_ratio=0.5"], "cadence_ratio=0.5", 1),
    ("rollout", [G, "severity=0.5"], "severity=0.5", 1),
    ("rollout", [G, "samples=[{stride_ratio: 1.0}]"], "cadence_ratio", 1),
    (
        "rollout",
        [
            G,
            "samples=[{stride_ratio: 1.0, cadence_ratio: 1.0},"
            " {stride_ratio: 1.0, cadence_ratio: 1.0, kappa: 50}]",
        ],
        "samples[1].kappa=50",
        1,
    ),
    ("rollout", [G, "video.enabled=true", "video.sample=3"], "video.sample=3", 1),
    ("rollout", [G, "kappa=abc"], "kappa=abc", 2),
    ("rollout", [G, "rollout.n_cycles=0"], "rollout.n_cycles=0", 1),
    ("rollout", [G, "seed=-1"], "seed=-1", 1),
    ("rollout", [G, "hydra.run.dir={file}/run"], "hydra.run.dir", 1),
    ("rollout", [G, "hydra.run.dir={loop}/run"], "is a broken symlink or a symlink loop", 1),
    ("rollout", [G, "severity=nan"], "severity=nan is not allowed; allowed: a finite number", 1),
    (
        "rollout",
        [G, "severity=0.0"],
        "severity=0.0 is not allowed; allowed: null (the simulation's pathology is 'healthy'",
        1,
    ),
    ("rollout", [G, ONE], "samples[0].severity=0.0 is not allowed; allowed: null", 1),
    ("rollout", [G, "samples=[1,2]"], "samples=[1, 2] is not allowed", 1),
    ("rollout", [G, "kappa=inf"], "kappa=inf", 1),
    (
        "rollout",
        [G, "mee=umberger2010"],
        "mee=umberger2010 is not allowed with config_from_generator=true",
        1,
    ),
    ("rollout", [G, "mee=umberger2010"], "allowed: groups_from_app=[mee] mee=umberger2010", 1),
    ("rollout", [G, "exo.kappa=[0,5]"], "exo.kappa=[0,5] is not allowed with config_from_generator", 1),
    ("rollout", [G, "pathology=crouch"], "pathology=crouch is not allowed with config_from_generator", 1),
    ("rollout", ["generator={nan_weights}"], "'{nan_weights}' holds non-finite weights", 1),
    ("rollout", ["generator={obs100}"], "{obs100} expects 100 observation features; its simulation gives", 1),
    ("rollout", ["generator={not_yaml}"], "{not_yaml}' stores a config that is not YAML", 1),
    (
        "rollout",
        ["generator={wide}"],
        "'{wide}' stores a training config that is not allowed: env.stride_ratio",
        1,
    ),
    ("pws", [], "generator/select", 1),
    ("pws", ["select=/nonexistent"], "select='/nonexistent'", 1),
    ("pws", ["select={empty}"], "select='{empty}'", 1),
    ("pws", [G, "grid.stride_ratio=[-1,1]"], "grid.stride_ratio", 1),
    ("pws", [G, "grid.cadence_ratio=[5.0]"], "grid.cadence_ratio=5.0", 1),
    ("pws", [G, "grid.stride_ratio=[0.1,1.0]"], "grid.stride_ratio=0.1", 1),
    ("pws", ["generator={garbage}"], "{garbage}", 1),
    ("pws", [G, "kappa=30"], "kappa=30", 1),
    ("pws", [G, "method=foo"], "method='foo'", 1),
    ("pws", [G, "v_real=-1"], "v_real=-1", 1),
    ("pws", [G, "severity=0.0"], "severity=0.0 is not allowed; allowed: null", 1),
    ("pws", [G, "v_real=inf"], "v_real=inf", 1),
    ("pws", [G, "grid.stride_ratio=[0.9,nan]"], "grid.stride_ratio=[0.9, nan]", 1),
    ("pws", [G, "mee.beta=2"], "mee.beta=2 is not allowed with config_from_generator=true", 1),
    ("sample", [], "generator", 2),
    ("sample", [G, "bounds.kappa=[0,1000]"], "bounds.kappa=[0.0, 1000.0]", 1),
    ("sample", [G, "bounds.kappa=[0,30]"], "bounds.kappa=[0.0, 30.0]", 1),
    ("sample", [G, "bounds.stride_ratio=[0.1,1.4]"], "bounds.stride_ratio", 1),
    ("sample", [G, "+bounds.severity=[0,0.3]"], "bounds.severity", 1),
    ("sample", [G, "n_samples=0"], "n_samples=0", 1),
    ("sample", [G, "n_samples=abc"], "n_samples=abc", 2),
    ("sample", [G, "method=grid", "n_samples=12"], "n_samples=12", 1),
    ("sample", ["generator={garbage}"], "{garbage}", 1),
    ("sample", [G, "seed=-1"], "seed=-1", 1),
    ("sample", [G, "dataset_dir={file}/ds"], "dataset_dir", 1),
    ("sample", [G, "dataset_dir={nan}"], "{nan}", 1),  # resume a dataset of another design
    ("sample", [G, "dataset_dir={not_dataset}"], "dataset_dir='{not_dataset}' is not allowed", 1),
    (
        "sample",
        [G, "dataset_dir={no_manifest}"],
        "(this one holds shard-000000000-000000003.npz, status-",
        1,
    ),
    ("sample", [G, "dataset_dir={loop}"], "{loop} is a broken symlink or a symlink loop", 1),
    ("sample", [G, "dataset_dir={half}"], "is not a readable shard", 1),
    (
        "sample",
        [G, "bounds.kappa=[0,inf]"],
        "bounds['kappa']=[0.0, inf] is not allowed; both ends must be finite",
        1,
    ),
    (
        "sample",
        [G, "env.stride_ratio=[0.5,1.0]"],
        "env.stride_ratio=[0.5,1.0] is not allowed with config_from",
        1,
    ),
    ("optimize", [], "dataset.path", 2),
    ("optimize", ["dataset.path=/nonexistent"], "dataset.path='/nonexistent'", 1),
    ("optimize", ["dataset.path={empty}"], "dataset.path='{empty}'", 1),
    ("optimize", ["dataset.path={nan}"], "0 valid samples (need >= 2): 120 failed (fall: 120)", 1),
    ("optimize", ["dataset.path={nan_sev}"], "0 valid samples", 1),
    ("optimize", ["dataset.path={nan}", "surrogate.epochs=abc"], "surrogate.epochs=abc", 2),
    ("optimize", ["dataset.path={nan}", "dataset.first=0"], "dataset.first=0 is not allowed", 1),
    (
        "optimize",
        ["dataset.path={nan}", "dataset.first=121"],
        "dataset.first=121 is not allowed; allowed: 1 .. 120",
        1,
    ),
    (
        "optimize",
        ["dataset.path=synthetic", "dataset.min_walked_ratio=1.5"],
        "dataset.min_walked_ratio=1.5",
        1,
    ),
    ("optimize", ["dataset.path=synthetic", "surrogate.epochs=0"], "surrogate.epochs=0", 1),
    ("optimize", ["dataset.path=synthetic", "surrogate.val_fraction=1.5"], "surrogate.val_fraction", 1),
    ("optimize", ["dataset.path=synthetic", "surrogate.foo=1"], "surrogate.foo", 2),
    ("optimize", ["dataset.path=synthetic", "optimizer.name=lbfgs"], "optimizer", 1),
    ("optimize", ["dataset.path=synthetic", "surrogate_loss=bogus"], "surrogate_loss/bogus", 2),
    ("optimize", ["dataset.path=synthetic", "gait=walk"], "gait='walk'", 1),
    ("optimize", ["dataset.path=synthetic", "speeds.num=0"], "speeds", 1),
    ("optimize", ["dataset.path=synthetic", "speeds.stop=5.0"], "speeds", 1),
    ("optimize", ["dataset.path=synthetic", "lambda_1=-1"], "lambda_1", 1),
    ("optimize", ["dataset.path=synthetic", "seed=-1"], "seed=-1", 1),
    ("optimize", [SYN, "lambda_1=inf"], "lambda_1=inf is not allowed; allowed: a finite number", 1),
    ("optimize", [SYN, "surrogate.lr_init=inf"], "surrogate.lr_init=inf", 1),
    ("optimize", [SYN, "speeds=[0.8,nan]"], "speeds", 1),
    (
        "optimize",
        [SYN, "surrogate.hidden=[]"],
        "surrogate.hidden=[] is not allowed; allowed: a non-empty list",
        1,
    ),
    ("optimize", [SYN, "surrogate.activations=[relu]"], "surrogate.activations=['relu'] is not allowed", 1),
    ("optimize", [SYN, "surrogate.activations=[bogus,tanh]"], "surrogate.activations=['bogus', 'tanh']", 1),
    *(
        []
        if CUDA
        else [("optimize", [SYN, "surrogate.device=cuda"], "surrogate.device='cuda' is not allowed", 1)]
    ),
    ("optimize", [SYN, "surrogate.device=tpu"], "surrogate.device='tpu' is not allowed", 1),
    ("optimize", ["dataset.path={ds50}"], "outside the manifest's [0, 50) (n_samples=50)", 1),
    ("optimize", ["dataset.path={inf_input}"], "sample 0 has kappa=inf, not the design's", 1),
    ("optimize", ["dataset.path={huge}"], "sample 0 has cot=-1e+308; allowed: finite values within", 1),
    ("optimize", ["dataset.path={half}"], "shard-000000000-000000003.npz is not a readable shard", 1),
    ("optimize", ["dataset.path={trunc}"], "{trunc}/manifest.json is not a dataset manifest (not JSON", 1),
    ("optimize", ["dataset.path={no_manifest}"], "no manifest.json in {no_manifest}", 1),
    ("study", [], "datasets", 2),
    ("study", ["datasets={crouch: [/nonexistent]}"], "/nonexistent", 1),
    ("study", ["datasets={crouch: [{nan}]}"], "{nan}", 1),
    ("study", [SEV], "datasets.crouch='{nan_sev}': 0 valid samples", 1),
    ("study", [SEV, "n_severities=2"], "n_severities=2", 1),
    ("study", [SEV, "min_walked_ratio=1.5"], "min_walked_ratio=1.5", 1),
    ("study", [SEV, "surrogate.epochs=abc"], "surrogate.epochs=abc", 2),
    ("study", [SEV, "severity_axis=log"], "severity_axis='log'", 1),
    ("study", ["datasets={limp: [{nan_sev}]}"], "limp", 1),
    ("study", [SEV, "lambda_2=inf"], "lambda_2=inf", 1),
    ("study", [SEV, "surrogate.hidden=[]"], "surrogate.hidden=[]", 1),
    ("report", [], "sweeps", 2),
    ("report", ["sweeps=/nonexistent"], "sweeps=/nonexistent", 1),
    ("report", ["sweeps={empty}"], "sweeps={empty}", 1),
    ("report", ["sweeps=[]"], "sweeps=[]", 1),
    ("report", ["sweeps={empty}", "v_real=-1"], "v_real=-1", 1),
    ("report", ["sweeps={empty}", "figures=maybe"], "figures=maybe", 2),
    ("report", ["sweeps={empty}", "hydra.run.dir={file}/out"], "hydra.run.dir", 1),
    (
        "report",
        ["sweeps={sweep_ok}", "metrics=[bogus]"],
        "metrics=['bogus'] is not allowed; allowed: metrics",
        1,
    ),
    ("report", ["sweeps={sweep_ok}", "label_by=[nosuch]"], "label_by=['nosuch'] is not allowed", 1),
    ("report", ["sweeps={sweep_bad_csv}"], "measures.csv line 3 has 2 fields, its header 3", 1),
    ("report", ["sweeps={sweep_bad_scalars}"], "loss.csv line 3 is not 'step,value' numbers", 1),
    ("report", ["sweeps={sweep_ok}", "v_real=nan"], "v_real=nan", 1),
]
# Documented inputs that work: (app, arguments, what the output must say, exit code)
WORKS = [
    ("optimize", [SYN, "speeds=[0.8,1.0,1.2]"], "objective", 0),
    ("rollout", [G, "groups_from_app=[mee]", "mee=umberger2010"], "sample 0:", 0),
    ("rollout", [G], "sample 0:", 0),
    # a job whose record is empty is listed as failed, the report made (report.py docstring)
    (
        "report",
        ["sweeps={sweep_empty_cfg}"],
        ".hydra/config.yaml is empty: the job's settings are unknown",
        0,
    ),
    # a {start, stop, num} grid axis (the default is a list) composes and runs; the untrained
    # generator does not walk, so evalPWS then fails with its own line
    ("pws", [G, "grid.stride_ratio={start: 1.0, stop: 1.0, num: 1}"], "none of the 1 grid rollouts", 1),
]
# Also as processes of their own: the interpreter's real exit path (before Hydra runs the task).
SOLO_CASES = [("train", ["seed=-1"]), ("report", [])]
SOLO = [i for i, case in enumerate(CASES) if (case[0], case[1]) in SOLO_CASES]


def _key(arg: str) -> str:
    return arg.lstrip("+~").split("=", 1)[0]


def argv_of(case: tuple, files: dict[str, str], run_dir: Path) -> list[str]:
    """The case's command line: small settings, its own arguments and a run dir of its own."""
    app, args, _, _ = case
    args = [fill(a, files) for a in args]
    own = {_key(a) for a in args}
    small = [a for a in SMALL[app] if _key(a) not in own]
    run = [] if "hydra.run.dir" in own else [f"hydra.run.dir={run_dir}"]
    return [*small, *args, *run]


def fill(text: str, files: dict[str, str]) -> str:
    for name, path in files.items():  # not str.format: the arguments hold YAML braces
        text = text.replace(f"{{{name}}}", path)
    return text


def _nan_dataset(path: Path, n: int, bounds: dict | None = None) -> str:
    """A dataset whose every rollout fell (CoT NaN, status 'fall'), as sample.py writes it."""
    from exoplore.optimize.dataset import CoTShardWriter, DatasetSpec, write_status

    writer = CoTShardWriter(path, DatasetSpec(n, bounds) if bounds else DatasetSpec(n))
    index = np.arange(n)
    cols = {**writer.inputs(index), "cot": np.full(n, np.nan)}
    write_status(
        path,
        index,
        {
            "reason": np.array(["fall"] * n),
            "measured_speed": np.full(n, np.nan),
            "n_cycles": np.zeros(n, dtype=np.int64),
            "cot_cv": np.full(n, np.nan),
        },
    )
    writer.write(index, cols)
    return str(path)


def _generator_variant(source: Path, path: Path, change) -> str:
    """A copy of the generator at ``source`` with ``change(payload)`` applied, saved to ``path``."""
    payload = torch.load(source, weights_only=True)
    change(payload)
    torch.save(payload, path)
    return str(path)


def _nan_weight(payload: dict) -> None:
    payload["posenet"]["mean_net"]["2.weight"][0, 0] = float("nan")


def _obs_100(payload: dict) -> None:
    """The same networks cut to 100 observation features (a generator of another model)."""
    pn, norm = payload["posenet"], payload["normalizer"]
    pn["obs_dim"] = 100
    pn["mean_net"]["0.weight"] = pn["mean_net"]["0.weight"][:, :100].clone()
    norm["mean"], norm["m2"] = norm["mean"][:100].clone(), norm["m2"][:100].clone()


def _stored(change):
    def apply(payload: dict) -> None:
        cfg = OmegaConf.create(payload["meta"]["config"])
        payload["meta"] = {**payload["meta"], "config": change(cfg)}

    return apply


def _wide(cfg) -> str:
    cfg.env.stride_ratio = "wide"
    return OmegaConf.to_yaml(cfg)


def _patch_shard(dataset: str, column: str, value: float) -> str:
    """Overwrite row 0 of ``column`` in the dataset's (only) shard."""
    (path,) = Path(dataset).glob("shard-*.npz")
    with np.load(path) as f:
        cols = {k: f[k] for k in f.files}
    cols[column][0] = value
    np.savez(path, **cols)
    return dataset


def _sweep(root: Path, config: str, files: dict[str, str]) -> str:
    """A sweep dir of one job: its .hydra/config.yaml text and result files."""
    job = root / "0"
    (job / ".hydra").mkdir(parents=True)
    (job / ".hydra" / "config.yaml").write_text(config)
    (job / ".hydra" / "overrides.yaml").write_text("[]\n")
    for name, text in files.items():
        (job / name).parent.mkdir(parents=True, exist_ok=True)
        (job / name).write_text(text)
    return str(root)


@pytest.fixture(scope="module")
def files(generator_path, tmp_path_factory) -> dict[str, str]:
    root = tmp_path_factory.mktemp("bad_inputs")
    os.mkfifo(root / "fifo")
    (root / "loop_a").symlink_to(root / "loop_b")
    (root / "loop_b").symlink_to(root / "loop_a")
    (root / "not_dataset").mkdir()
    (root / "not_dataset" / "notes.txt").write_text("someone's folder")
    no_manifest = Path(_nan_dataset(root / "no_manifest", 4))
    (no_manifest / "manifest.json").unlink()
    half = Path(_nan_dataset(root / "half", 4))
    (shard,) = half.glob("shard-*.npz")
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2])
    ds50 = Path(_nan_dataset(root / "ds50", 200))
    (ds50 / "manifest.json").write_text(
        json.dumps({**json.loads((ds50 / "manifest.json").read_text()), "n_samples": 50})
    )
    trunc = Path(_nan_dataset(root / "trunc", 4))
    (trunc / "manifest.json").write_text((trunc / "manifest.json").read_text()[:40])
    scalars = "step,value\n1,0.5\n2,oops\n3,0.25\n"
    measures = "valid,kappa,cot_per_kg\nTrue,0,3.0\nTrue,5\n"
    (root / "garbage.pt").write_bytes(b"\x80\x03 not a torch file " * 8)
    torch.save({"weights": torch.zeros(2)}, root / "other.pt")
    (root / "empty").mkdir()
    (root / "plain_file").write_text("a file, not a directory")
    severity = {
        "stride_ratio": [0.2, 1.4],
        "cadence_ratio": [0.7, 1.4],
        "kappa": [0.0, 21.0],
        "delay": [0.0, 0.5],
        "severity": [0.55, 1.0],
    }
    return {
        "gen": str(generator_path),
        "garbage": str(root / "garbage.pt"),
        "other": str(root / "other.pt"),
        "empty": str(root / "empty"),
        "file": str(root / "plain_file"),
        "nan": _nan_dataset(root / "nan", 120),
        "nan_sev": _nan_dataset(root / "nan_sev", 40, severity),
        "root": str(root),
        "fifo": str(root / "fifo"),
        "loop": str(root / "loop_a"),
        "nan_weights": _generator_variant(generator_path, root / "nan_weights.pt", _nan_weight),
        "obs100": _generator_variant(generator_path, root / "obs100.pt", _obs_100),
        "not_yaml": _generator_variant(generator_path, root / "not_yaml.pt", _stored(lambda _: "a: [1, 2")),
        "wide": _generator_variant(generator_path, root / "wide.pt", _stored(_wide)),
        "not_dataset": str(root / "not_dataset"),
        "no_manifest": str(no_manifest),
        "half": str(half),
        "ds50": str(ds50),
        "trunc": str(trunc),
        "inf_input": _patch_shard(_nan_dataset(root / "inf_input", 4), "kappa", np.inf),
        "huge": _patch_shard(_nan_dataset(root / "huge", 4), "cot", -1e308),
        "sweep_ok": _sweep(root / "sweep_ok", "seed: 0\n", {"logs/scalars/loss.csv": "step,value\n1,0.5\n"}),
        "sweep_bad_csv": _sweep(root / "sweep_bad_csv", "seed: 0\n", {"measures.csv": measures}),
        "sweep_bad_scalars": _sweep(
            root / "sweep_bad_scalars", "seed: 0\n", {"logs/scalars/loss.csv": scalars}
        ),
        "sweep_empty_cfg": _sweep(root / "sweep_empty_cfg", "", {"summary.json": "{}"}),
    }


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    return {**env, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", **extra}


def _run_app_cases(name: str, cases: list[tuple[str, list[str]]], work: Path) -> list[dict]:
    spec, out = work / f"{name}_cases.json", work / f"{name}_results.json"
    spec.write_text(json.dumps([[str(ROOT / f"{app}.py"), argv] for app, argv in cases]))
    run = subprocess.run(
        [sys.executable, str(DRIVER), str(spec), str(out)],
        cwd=work,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0 and out.is_file(), run.stderr[-3000:]
    return json.loads(out.read_text())


def _run_solo(argv: list[str], app: str, work: Path, **env: str) -> dict:
    run = subprocess.run(
        [sys.executable, str(ROOT / f"{app}.py"), *argv],
        cwd=work,
        env=_env(**env),
        capture_output=True,
        text=True,
        timeout=240,
    )
    return {"code": run.returncode, "stdout": run.stdout, "stderr": run.stderr}


@pytest.fixture(scope="module")
def results(files) -> dict[str, dict]:
    """Every case's {code, stdout, stderr}: one driver process per group plus the solo runs, at once."""
    work = Path(files["root"])
    table = {str(i): case for i, case in enumerate(CASES)}
    table.update({f"works{i}": (app, args, "", code) for i, (app, args, _, code) in enumerate(WORKS)})
    argvs = {i: argv_of(case, files, work / "runs" / i) for i, case in table.items()}
    jobs = {}
    with ThreadPoolExecutor(WORKERS) as pool:
        for k, apps in enumerate(GROUPS):
            ids = [i for i, case in table.items() if case[0] in apps]
            cases = [(table[i][0], argvs[i]) for i in ids]
            jobs[k] = (ids, pool.submit(_run_app_cases, f"group{k}", cases, work))
        solo = {i: pool.submit(_run_solo, argvs[str(i)], CASES[i][0], work) for i in SOLO}
        full_argv = argv_of(("report", ["sweeps={empty}"], "", 1), files, work / "runs" / "full")
        full = pool.submit(_run_solo, full_argv, "report", work, HYDRA_FULL_ERROR="1")
        sweep_argv = ["-m", f"sweeps={files['empty']}", f"hydra.sweep.dir={work / 'sweep'}"]
        sweep = pool.submit(_run_solo, sweep_argv, "report", work)
        out = {f"solo{i}": job.result() for i, job in solo.items()}
        for ids, job in jobs.values():
            out.update({str(i): r for i, r in zip(ids, job.result(), strict=True)})
        out["full_error"], out["multirun"] = full.result(), sweep.result()
    return out


def _check_one_line(result: dict, needle: str, code: int) -> None:
    text = result["stdout"] + result["stderr"]
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert result["code"] == code, text[-2000:]
    assert len(lines) <= 3 and "Traceback" not in text, text[-2000:]
    errors = [ln for ln in lines if ln.startswith("error: ")]
    assert len(errors) == 1 and needle in errors[0], text[-2000:]


@pytest.mark.parametrize("index", range(len(CASES)), ids=[f"{c[0]}:{' '.join(c[1])[:60]}" for c in CASES])
def test_bad_input_is_one_line(index, results, files):
    _, _, needle, code = CASES[index]
    _check_one_line(results[str(index)], fill(needle, files), code)


@pytest.mark.parametrize("index", range(len(WORKS)), ids=[f"{c[0]}:{' '.join(c[1])[:60]}" for c in WORKS])
def test_a_documented_input_works(index, results, files):
    _, _, needle, code = WORKS[index]
    res = results[f"works{index}"]
    text = res["stdout"] + res["stderr"]
    assert res["code"] == code and "Traceback" not in text and fill(needle, files) in text, text[-2000:]


def _works_dir(files: dict[str, str], app: str, *args: str) -> Path:
    i = next(i for i, case in enumerate(WORKS) if case[:2] == (app, list(args)))
    return Path(files["root"]) / "runs" / f"works{i}"


def test_a_speeds_list_is_optimised_at_those_speeds(results, files):
    rows = (
        (_works_dir(files, "optimize", SYN, "speeds=[0.8,1.0,1.2]") / "optimum.csv").read_text().splitlines()
    )
    assert [round(float(r.split(",")[0]), 6) for r in rows[1:]] == [0.8, 1.0, 1.2], rows


def test_the_run_records_the_simulation_it_used(results, files):
    """.hydra/config.yaml holds the groups the rollouts used: the generator's stored ones
    (its smoke-size MCN, 4 s episodes), the app's own mee with groups_from_app=[mee], and the
    machine keys of the command line; never the app's defaults that were replaced."""
    stored = OmegaConf.create(torch.load(files["gen"], weights_only=True)["meta"]["config"])
    for args, mee in (
        ([G], stored.mee.name),
        ([G, "groups_from_app=[mee]", "mee=umberger2010"], "umberger2010"),
    ):
        run = _works_dir(files, "rollout", *args)
        recorded = OmegaConf.load(run / ".hydra" / "config.yaml")
        assert recorded.mee.name == mee and list(recorded.mcn.hidden) == list(stored.mcn.hidden) == [64, 64]
        assert recorded.env.horizon_s == stored.env.horizon_s and recorded.env.physics_threads == 1
        assert (
            recorded.generator == files["gen"]
            and json.loads((run / "summary.json").read_text())["n_samples"] == 1
        )


@pytest.mark.parametrize("index", SOLO, ids=[f"{CASES[i][0]}:{' '.join(CASES[i][1])}" for i in SOLO])
def test_bad_input_in_a_process_of_its_own(index, results, files):
    _, _, needle, code = CASES[index]
    _check_one_line(results[f"solo{index}"], fill(needle, files), code)


def test_a_sweep_job_fails_with_one_line_inside_hydra(results):
    """-m skips the pre-check: the task's own checks (exoplore.apps.cli.task) give the line."""
    _check_one_line(results["multirun"], "holds no Hydra job", 1)


def test_hydra_full_error_shows_the_traceback(results):
    res = results["full_error"]
    assert res["code"] != 0 and "Traceback" in res["stderr"] and "holds no Hydra job" in res["stderr"]


# ------------------------------------------------------------------------------- in this process
def _exit_message(exc: pytest.ExceptionInfo) -> str:
    return str(exc.value.code)


def test_a_full_disk_is_one_line():
    with pytest.raises(SystemExit) as exc, work_errors():
        raise OSError(errno.ENOSPC, "No space left on device", "/data/shard-0.npz")
    assert _exit_message(exc) == "error: disk full: /data/shard-0.npz (No space left on device)"
    if Path("/dev/full").exists():  # a real ENOSPC from the kernel
        with pytest.raises(SystemExit) as exc, work_errors(), open("/dev/full", "wb") as fh:
            fh.write(b"x" * 4096)
            fh.flush()
        assert _exit_message(exc).startswith("error: disk full:")


def test_an_unwritable_output_is_one_line_and_other_errors_keep_their_traceback():
    with pytest.raises(SystemExit) as exc, work_errors():
        raise PermissionError(errno.EACCES, "Permission denied", "/ro/summary.json")
    assert _exit_message(exc) == "error: cannot write: /ro/summary.json (Permission denied)"
    with pytest.raises(FileNotFoundError), work_errors():  # not an input problem: a bug keeps its traceback
        raise FileNotFoundError(errno.ENOENT, "No such file or directory", "/x")
    with pytest.raises(ZeroDivisionError), input_errors():
        raise ZeroDivisionError


def test_hydra_full_error_keeps_the_exception(monkeypatch):
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(ConfigError, match="seed=-1"), input_errors():
        raise ConfigError("seed=-1 is not allowed")


def _compose(name: str, overrides: list[str]):
    from hydra import compose, initialize_config_dir

    import exoplore.apps.rollout  # noqa: F401  (rollout_schema)
    import exoplore.apps.sample  # noqa: F401  (sample_schema)

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(name, overrides)


def test_allowed_extrapolation_is_a_warning_in_the_manifest(files, tmp_path):
    from exoplore.apps.sample import check_sampling
    from exoplore.optimize.dataset import CoTShardWriter, read_manifest

    cfg = _compose(
        "sample",
        [
            f"generator={files['gen']}",
            "n_samples=4",
            "bounds.kappa=[0,30]",
            "allow_extrapolation=true",
            f"dataset_dir={tmp_path / 'ds'}",
        ],
    )
    plan = check_sampling(cfg, tmp_path)
    assert plan.spec.warnings == [
        "bounds.kappa=[0.0, 30.0] is outside the generator's training range "
        "[0, 21] N m (its exo.kappa): extrapolating (allow_extrapolation=true)"
    ]
    CoTShardWriter(plan.dataset_dir, plan.spec)
    assert read_manifest(plan.dataset_dir).warnings == plan.spec.warnings
    assert check_sampling(cfg, tmp_path).spec.design_json() == read_manifest(plan.dataset_dir).design_json()


def test_allowed_extrapolation_of_a_rollout_is_a_warning(files):
    from exoplore.apps.rollout import check_rollout

    gen = f"generator={files['gen']}"
    cfg = _compose("rollout", [gen, "kappa=30", "cadence_ratio=0.6", "allow_extrapolation=true"])
    warnings = check_rollout(cfg).warnings[files["gen"]]
    assert [w.split(" is outside")[0] for w in warnings] == ["cadence_ratio=0.6", "kappa=30.0"]
    with pytest.raises(ConfigError, match="kappa=500.0 is not allowed; allowed: values in \\[0, 100\\] N m"):
        check_rollout(_compose("rollout", [gen, "kappa=500", "allow_extrapolation=true"]))


def test_a_full_disk_inside_an_atomic_write_names_the_file(tmp_path):
    """A write into an open file that fails (ENOSPC) names no file: atomic_write names its target."""
    from exoplore.atomic import atomic_write

    def full(_fh):
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(SystemExit) as exc, work_errors():
        atomic_write(tmp_path / "ckpt_3.pt", full)
    assert _exit_message(exc) == f"error: disk full: {tmp_path / 'ckpt_3.pt'} (No space left on device)"
    assert list(tmp_path.iterdir()) == []


def test_every_float_of_a_typed_config_is_finite_unless_its_schema_says_so():
    from dataclasses import dataclass, field

    from exoplore.config import NONFINITE, check_finite

    @dataclass
    class Inner:
        gain: float = 1.0
        pair: list[float] = field(default_factory=lambda: [0.0, 1.0])

    @dataclass
    class Root:
        inner: Inner = field(default_factory=Inner)
        free: dict = field(default_factory=dict)  # a free-form group (mee, optimizer, ...)
        bound: float = field(default=float("inf"), metadata=NONFINITE)

    check_finite(Root())
    for root, message in [
        (Root(inner=Inner(gain=float("nan"))), "inner.gain=nan is not allowed; allowed: a finite number"),
        (
            Root(inner=Inner(pair=[0.0, float("inf")])),
            "inner.pair=[0.0, inf] is not allowed; allowed: finite",
        ),
        (Root(free={"terms": [{"w": -float("inf")}]}), "free.terms[0].w=-inf is not allowed"),
    ]:
        with pytest.raises(ConfigError, match=message.replace("[", "\\[").replace("]", "\\]")):
            check_finite(root)


def test_a_list_or_mapping_key_is_replaced_not_merged():
    from exoplore.apps.cli import quote_override, replace_either_form

    argv = ["speeds=[0.8,1.0]", "speeds.num=4", "speeds={start: 1, stop: 2, num: 3}", "x=[1]"]
    assert replace_either_form(argv, ("speeds",)) == [
        "speeds=null",
        "speeds=[0.8,1.0]",
        "speeds.num=4",
        "speeds=null",
        "speeds={start: 1, stop: 2, num: 3}",
        "x=[1]",
    ]
    assert quote_override("/runs/a b") == "'/runs/a b'" and quote_override("/runs/it's") is None
