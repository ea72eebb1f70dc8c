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

from exoplore.apps.cli import input_errors, work_errors
from exoplore.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]
DRIVER = Path(__file__).resolve().parent / "app_cases.py"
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
    ("optimize", [], "dataset.path", 2),
    ("optimize", ["dataset.path=/nonexistent"], "dataset.path='/nonexistent'", 1),
    ("optimize", ["dataset.path={empty}"], "dataset.path='{empty}'", 1),
    ("optimize", ["dataset.path={nan}"], "0 valid samples (need >= 2): 120 failed (fall: 120)", 1),
    ("optimize", ["dataset.path={nan_sev}"], "0 valid samples", 1),
    ("optimize", ["dataset.path={nan}", "surrogate.epochs=abc"], "surrogate.epochs=abc", 2),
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
    ("study", [], "datasets", 2),
    ("study", ["datasets={crouch: [/nonexistent]}"], "/nonexistent", 1),
    ("study", ["datasets={crouch: [{nan}]}"], "{nan}", 1),
    ("study", [SEV], "datasets.crouch='{nan_sev}': 0 valid samples", 1),
    ("study", [SEV, "n_severities=2"], "n_severities=2", 1),
    ("study", [SEV, "surrogate.epochs=abc"], "surrogate.epochs=abc", 2),
    ("study", [SEV, "severity_axis=log"], "severity_axis='log'", 1),
    ("study", ["datasets={limp: [{nan_sev}]}"], "limp", 1),
    ("report", [], "sweeps", 2),
    ("report", ["sweeps=/nonexistent"], "sweeps=/nonexistent", 1),
    ("report", ["sweeps={empty}"], "sweeps={empty}", 1),
    ("report", ["sweeps=[]"], "sweeps=[]", 1),
    ("report", ["sweeps={empty}", "v_real=-1"], "v_real=-1", 1),
    ("report", ["sweeps={empty}", "figures=maybe"], "figures=maybe", 2),
    ("report", ["sweeps={empty}", "hydra.run.dir={file}/out"], "hydra.run.dir", 1),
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


@pytest.fixture(scope="module")
def files(generator_path, tmp_path_factory) -> dict[str, str]:
    root = tmp_path_factory.mktemp("bad_inputs")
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
        timeout=400,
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
    argvs = {i: argv_of(case, files, work / "runs" / str(i)) for i, case in enumerate(CASES)}
    jobs = {}
    with ThreadPoolExecutor(WORKERS) as pool:
        for k, apps in enumerate(GROUPS):
            ids = [i for i, case in enumerate(CASES) if case[0] in apps]
            cases = [(CASES[i][0], argvs[i]) for i in ids]
            jobs[k] = (ids, pool.submit(_run_app_cases, f"group{k}", cases, work))
        solo = {i: pool.submit(_run_solo, argvs[i], CASES[i][0], work) for i in SOLO}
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


def test_the_table_is_big_enough():
    assert len(CASES) >= 40 and {c[0] for c in CASES} == set(SMALL) == {a for g in GROUPS for a in g}


@pytest.mark.parametrize("index", range(len(CASES)), ids=[f"{c[0]}:{' '.join(c[1])[:60]}" for c in CASES])
def test_bad_input_is_one_line(index, results, files):
    _, _, needle, code = CASES[index]
    _check_one_line(results[str(index)], fill(needle, files), code)


@pytest.mark.parametrize("index", SOLO, ids=[f"{CASES[i][0]}:{' '.join(CASES[i][1])}" for i in SOLO])
def test_bad_input_in_a_process_of_its_own(index, results, files):
    _, _, needle, code = CASES[index]
    _check_one_line(results[f"solo{index}"], fill(needle, files), code)


def test_a_sweep_job_fails_with_one_line_inside_hydra(results):
    """-m skips the pre-check: the task's own checks (exoplore.apps.cli.run_checked) give the line."""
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
