"""One-line errors for every app (train, rollout, pws, sample, optimize, study, report).

Why: a bad input should cost a second and say what to change, not end in a traceback after the
env is built. Every app checks its inputs before any work; a failure prints one line
``error: <key>=<value> ...; allowed: ...`` and exits 1, or 2 for usage (a command line that
does not compose: unknown key or option, wrong type, missing required value, bad flag).
``HYDRA_FULL_ERROR=1`` turns all of this off and shows the original exception with its traceback.

:func:`task` makes each root script's ``main`` from its app's checks and work, in two stages:

- before Hydra runs (a plain run): Hydra's own argument parser, composition, the writable run
  dir and the app's checks (config, generator and dataset files, ranges), before Hydra creates
  the run dir; for the apps with one writer per run dir (train.py, sample.py) it also takes the
  run dir's lock (exoplore/apps/runlock.py) before Hydra writes ``.hydra/*.yaml`` there, so a
  refused second writer leaves the first one's record alone;
- the Hydra task (``hydra.main`` on the absolute ``conf/`` beside the script; also each job of
  a ``-m`` sweep): the app's checks again under :func:`input_errors`, the one conversion of the
  composed config into what the work takes (train.py: the typed
  :class:`~exoplore.config.TrainConfig`), then the work under :func:`work_errors` (a late
  ``ConfigError``, a full disk or an unwritable file); its return value is the job's (what a
  sweeper reads: train.py's last metrics) and ``main()``'s.

Library functions raise ordinary exceptions (``ConfigError``, ``ValueError``, ...); only these
app boundaries turn them into one line.
"""

from __future__ import annotations

import errno
import functools
import logging
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TypeVar

from exoplore.config import ConfigError, check

if TYPE_CHECKING:
    from omegaconf import DictConfig

FAILED, USAGE = 1, 2
# OSErrors that mean "the output cannot be written", not a bug
DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS})
# Hydra flags that do not run the task (help, --cfg, ...) or run several (-m): no pre-check
NO_PRECHECK_FLAGS = (
    "help",
    "hydra_help",
    "cfg",
    "info",
    "shell_completion",
    "multirun",
    "experimental_rerun",
    "config_path",
    "config_name",
    "config_dir",
)
T = TypeVar("T")
R = TypeVar("R")


class UsageError(ConfigError):
    """A command line that does not compose (exit code 2)."""


def full_errors() -> bool:
    """Hydra's switch for complete tracebacks (same test as Hydra's own)."""
    return os.environ.get("HYDRA_FULL_ERROR") == "1"


def one_line(text: str) -> str:
    """The non-empty lines of ``text`` joined with '; ' (messages of Hydra and OmegaConf span lines)."""
    lines = [ln.strip().rstrip(".") for ln in str(text).splitlines()]
    return "; ".join(ln for ln in lines if ln)


def first_line(text: Any) -> str:
    """The first non-empty line (OmegaConf appends ``full_key:``/``object_type=`` lines)."""
    return next((ln.strip() for ln in str(text).splitlines() if ln.strip()), "")


def message_of(err: BaseException) -> str:
    """What an exception says, without Python's decorations (quotes of KeyError, errno prefix)."""
    from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

    if isinstance(err, MissingMandatoryValue):
        key = err.full_key or "a key"
        return f"{key} is required (it is ??? in the config); give {key}=VALUE"
    if isinstance(err, OmegaConfBaseException) and getattr(err, "full_key", None):
        return f"{err.full_key}: {first_line(getattr(err, 'msg', None) or err)}"
    if isinstance(err, KeyError) and err.args:
        return str(err.args[0])
    if isinstance(err, OSError) and err.filename and err.strerror:
        return f"{err.filename}: {err.strerror}"
    return str(err)


def fail(message: str, code: int = FAILED) -> NoReturn:
    """Exit with ``error: message`` on one line (the message of SystemExit, for sweep job status)."""
    line = f"error: {one_line(message)}"
    if code == FAILED:
        raise SystemExit(line)
    print(line, file=sys.stderr)
    raise SystemExit(code)


def _exit_code(err: BaseException) -> int:
    from omegaconf.errors import MissingMandatoryValue

    return USAGE if isinstance(err, (UsageError, MissingMandatoryValue)) else FAILED


@contextmanager
def input_errors() -> Iterator[None]:
    """Around an app's checks: a bad value, file or config key -> one line (module docstring)."""
    from omegaconf.errors import OmegaConfBaseException

    try:
        yield
    except (ValueError, KeyError, OSError, OmegaConfBaseException) as err:
        if full_errors():
            raise
        fail(message_of(err), _exit_code(err))


@contextmanager
def work_errors() -> Iterator[None]:
    """Around an app's work: a config error found late, a full disk or an unwritable output -> one line."""
    try:
        yield
    except ConfigError as err:
        if full_errors():
            raise
        fail(str(err))
    except OSError as err:
        if full_errors() or err.errno not in DISK_ERRNOS:
            raise
        what = "disk full" if err.errno in (errno.ENOSPC, errno.EDQUOT) else "cannot write"
        fail(f"{what}: {err.filename or output_place()} ({err.strerror})")


def output_place() -> str:
    """Where the outputs go when an OSError names no file: this Hydra job's run dir."""
    from hydra.core.hydra_config import HydraConfig

    if HydraConfig.initialized():
        return f"a file in {HydraConfig.get().runtime.output_dir}"
    return "an output file"


def check_writable(key: str, path: str | os.PathLike) -> Path:
    """An output directory that exists or can be created: its nearest existing parent is a
    writable directory. Returns the path; raises :class:`ConfigError` naming ``key``."""
    target = Path(path).absolute()
    probe = target
    while not probe.exists() and probe != probe.parent:
        check(
            not os.path.lexists(probe),  # a link to nothing: mkdir would fail on it, after the checks
            key,
            str(path),
            f"a directory that can be written ({probe} is a broken symlink or a symlink loop)",
        )
        probe = probe.parent
    check(probe.is_dir(), key, str(path), f"a directory that can be written ({probe} is not a directory)")
    check(
        os.access(probe, os.W_OK | os.X_OK),
        key,
        str(path),
        f"a directory that can be written ({probe} is not writable)",
    )
    return target


# ------------------------------------------------------------------------------ the root scripts' main
def task(
    script: str,
    config_name: str,
    check: Callable[[DictConfig], T],
    work: Callable[[DictConfig, T], R],
    *,
    precheck: Callable[[DictConfig], Any] | None = None,
    lock_run_dir: bool = False,
    list_or_mapping: tuple[str, ...] = (),
) -> Callable[[], R | None]:
    """The ``main()`` of the root script ``script`` (its ``__file__``): composes
    ``conf/<config_name>.yaml`` beside it and runs ``work(cfg, check(cfg))`` as a Hydra task.

    ``check(cfg)``: every input of the app and the one conversion of the composed config into
    what ``work`` takes (a :class:`~exoplore.config.TrainConfig`, an app's plan); a bad input is
    one line (module docstring). ``main()`` returns the work's value (None when no task ran:
    ``--help``, ``--cfg``; or several: ``-m``, whose jobs' values go to the sweeper).

    Before Hydra runs, a plain run's command line is parsed as Hydra does, composed, its
    ``hydra.run.dir`` checked writable and ``precheck(cfg)`` run (default ``check``; sample.py's
    check without the run dir, which Hydra has not made yet), so a bad input fails in one
    composition, before Hydra creates the run dir (the task checks again: cheap next to the
    work). Flags that print instead of run (``--help``, ``--cfg``) and multiruns skip it: a
    sweep's jobs are checked one by one in their tasks.

    ``lock_run_dir``: after the checks pass, hold the run dir's writer lock until the app ends
    (the task's own hold nests in it), with ``hydra.run.dir`` pinned to the dir the pre-check
    resolved (``${now:...}`` is resolved once), so Hydra writes ``.hydra/`` only into a dir
    this process holds. ``list_or_mapping``: keys that take a list or a ``{start, stop, num}``
    mapping (optimize.py's ``speeds``, pws.py's grid axes): Hydra merges ``speeds=[...]`` into
    the default mapping and fails (``Cannot merge DictConfig with ListConfig``), so such an
    override is applied as ``speeds=null speeds=[...]``: the value replaces the default.
    """
    import hydra

    conf_dir = Path(script).resolve().parent / "conf"
    returned: list[R] = []

    @functools.wraps(work)  # Hydra names the job after the unwrapped work's module (train, ...)
    def job(cfg: DictConfig) -> R:
        with input_errors():
            checked = check(cfg)
        with work_errors():
            value = work(cfg, checked)
        returned[:] = [value]
        return value

    hydra_main = hydra.main(config_path=str(conf_dir), config_name=config_name, version_base="1.3")(job)

    def main() -> R | None:
        returned.clear()
        argv = sys.argv[1:] = replace_either_form(sys.argv[1:], list_or_mapping)
        overrides = None if full_errors() else plain_overrides(argv)
        run_dir = None
        if overrides is not None:
            run_dir = precheck_command_line(conf_dir, config_name, overrides, precheck or check)
        if lock_run_dir and run_dir is not None:
            _main_holding(hydra_main, run_dir)
        else:
            hydra_main()
        return returned[0] if len(returned) == 1 and not _multirun(argv) else None

    main.__doc__ = f"Run {Path(script).name} on this command line (exoplore.apps.cli.task)."
    return main


def _multirun(argv: list[str]) -> bool:
    """``-m``/``--multirun`` on the command line (several jobs: their values go to the sweeper)."""
    from hydra._internal.utils import get_args_parser

    return bool(get_args_parser().parse_args(argv).multirun)


def replace_either_form(argv: list[str], keys: tuple[str, ...]) -> list[str]:
    """``key=[...]`` or ``key={...}`` for a key of ``keys`` becomes ``key=null key=...`` (see
    :func:`task`)."""
    out = []
    for arg in argv:
        key, sep, value = arg.partition("=")
        if sep and key in keys and value.lstrip().startswith(("[", "{")):
            out.append(f"{key}=null")
        out.append(arg)
    return out


def _main_holding(main: Callable[[], Any], run_dir: str) -> None:
    """``main()`` holding the writer lock of ``run_dir`` (one line, exit 1, when another run holds it)."""
    from exoplore.apps.runlock import run_dir_lock

    path = Path(run_dir).absolute()
    quoted = quote_override(str(path))
    held = ExitStack()
    with input_errors():
        held.enter_context(run_dir_lock(path))  # before Hydra makes the dir and writes .hydra/ into it
    with held:
        if quoted:
            sys.argv[1:] = [*sys.argv[1:], f"hydra.run.dir={quoted}"]
        main()


def quote_override(text: str) -> str | None:
    """``text`` as a quoted Hydra override value, or None for one that quoting cannot keep as it
    is (a quote, a backslash or an interpolation: then Hydra resolves ``hydra.run.dir`` itself)."""
    if any(c in text for c in "'\\") or "${" in text:
        return None
    return f"'{text}'"


def plain_overrides(argv: list[str]) -> list[str] | None:
    """The overrides of a plain run, None when a flag asks for something else; a bad flag exits 2."""
    from hydra._internal.utils import get_args_parser

    parser = get_args_parser()
    parser.error = lambda message: fail(message, USAGE)  # argparse would print its usage block
    args = parser.parse_args(argv)
    if any(getattr(args, flag, None) for flag in NO_PRECHECK_FLAGS):
        return None
    return list(args.overrides)


def precheck_command_line(
    conf_dir: Path, config_name: str, overrides: list[str], validate: Callable[[Any], Any]
) -> str | None:
    """Compose, check the run dir and validate, exiting with one line on the first problem;
    returns the run dir as resolved here (None when it does not resolve)."""
    global _PRECHECK_OVERRIDES
    from omegaconf import OmegaConf, open_dict

    cfg = compose_or_exit(conf_dir, config_name, overrides)
    with input_errors():
        run_dir = OmegaConf.select(cfg, "hydra.run.dir", throw_on_resolution_failure=False)
        if run_dir:
            check_writable("hydra.run.dir", run_dir)
        with open_dict(cfg):  # the job's config, still typed (a masked copy would lose the schema)
            del cfg["hydra"]
        logging.disable(logging.WARNING)  # the task validates again and logs its warnings once
        _PRECHECK_OVERRIDES = list(overrides)
        try:
            validate(cfg)
        finally:
            logging.disable(logging.NOTSET)
            _PRECHECK_OVERRIDES = None
    return str(run_dir) if run_dir else None


# The command line's overrides while the pre-check validates (Hydra records them only in the task).
_PRECHECK_OVERRIDES: list[str] | None = None


def task_overrides() -> list[str]:
    """This run's command-line overrides: the pre-check's before Hydra runs, Hydra's record of
    the job (``hydra.overrides.task``) inside the task, [] outside an app (a library call)."""
    from hydra.core.hydra_config import HydraConfig

    if _PRECHECK_OVERRIDES is not None:
        return list(_PRECHECK_OVERRIDES)
    if HydraConfig.initialized():
        return [str(o) for o in HydraConfig.get().overrides.task]
    return []


def compose_or_exit(conf_dir: Path, config_name: str, overrides: list[str]) -> Any:
    """The composed config (with its ``hydra`` node); a command line that does not compose exits 2."""
    from hydra import compose, initialize_config_dir
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException, MissingConfigException
    from omegaconf.errors import OmegaConfBaseException

    parser = OverridesParser.create()
    for override in overrides:  # one at a time, so the message names the bad one
        try:
            parser.parse_overrides([override])
        except HydraException as err:
            fail(f"cannot parse the override {override!r}: {one_line(err).split('; See https')[0]}", USAGE)
    try:
        with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
            cfg = compose(config_name, overrides, return_hydra_config=True)
            check_choices(cfg, conf_dir)
    except UsageError as err:
        fail(str(err), USAGE)
    except MissingConfigException as err:
        lines = str(err).splitlines()
        options = f"; allowed: {', '.join(err.options)}" if err.options else ""
        fail(f"{lines[0]}{options}", USAGE)
    except (HydraException, OmegaConfBaseException) as err:
        cause = f"; {first_line(err.__cause__)}" if err.__cause__ else ""
        fail(f"{one_line(err)}{cause}", USAGE)
    return cfg


def check_choices(cfg: Any, conf_dir: Path) -> None:
    """Every chosen group option exists: an ``optional`` group (``experiment``) would skip a typo."""
    from hydra.core.global_hydra import GlobalHydra

    loader = GlobalHydra.instance().config_loader()
    for group, option in cfg.hydra.runtime.choices.items():
        if option is None or group.startswith("hydra/") or (conf_dir / group / f"{option}.yaml").is_file():
            continue  # the file test first: listing a group's options costs 0.1 s
        options = loader.get_group_options(group)
        if options and option not in options:
            raise UsageError(f"{group}={option!r} is not allowed; allowed: {', '.join(options)}")
