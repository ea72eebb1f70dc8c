"""One small registry shared by every pluggable component family.

A family (reward terms, metabolic models, pathologies, surrogate losses, optimisers) is one
``Registry``; a component joins it with the ``@REGISTRY.register("name")`` decorator and is
found again by name. Config files name a registered component (``name: hei``) or point at any
importable class with ``_target_`` (see :func:`build`), so a user's own module plugs in without
editing exoplore.

A config read from a file (a generator's or a checkpoint's stored training config) is data, not
code: :func:`read_stored_config` refuses Hydra's instantiation keys (``_target_``, ``_args_``,
``_partial_``, ...), resolver interpolations (``${oc.env:...}``, a custom resolver) and any value
that is not a number, string, bool, null, list or mapping, before anything reads it. Such a
config can only name registered components by ``name``, so nothing in it is imported or called;
``_target_`` plug-ins come from the command line and the user's own config files only.
"""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Any, Generic, TypeVar

import hydra.utils

from exoplore.config import ConfigError

T = TypeVar("T")

PLAIN_LEAVES = (str, int, float, bool, type(None))
# A reference to another key of the same config (``${seed}``, ``${ppo.lr}``): it reads a value
# and calls nothing; every other ``${`` (a resolver call, a nested or escaped one) is refused.
NODE_REFERENCE = re.compile(r"\$\{[A-Za-z0-9_.\[\]-]+\}")
MAX_SHOWN = 60
ALLOWED_STORED = (
    "registered component names (name: ...) and plain values "
    "(numbers, strings, booleans, null, lists, mappings)"
)


class Registry(Generic[T]):
    """Name -> component map for one family, with errors that list what is there."""

    def __init__(self, family: str) -> None:
        self.family = family
        self._items: dict[str, T] = {}

    def register(self, name: str) -> Callable[[T], T]:
        """Decorator: ``@REWARDS.register("gait")`` above a class or function."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self.family} name must be a non-empty string, got {name!r}")

        def add(obj: T) -> T:
            if name in self._items and self._items[name] is not obj:
                raise KeyError(
                    f"{self.family} '{name}' is already registered "
                    f"(by {_qualname(self._items[name])}); pick another name"
                )
            self._items[name] = obj
            return obj

        return add

    def get(self, name: str) -> T:
        try:
            return self._items[name]
        except KeyError:
            raise KeyError(
                f"unknown {self.family} '{name}'; registered: {', '.join(self.names()) or '(none)'}"
            ) from None

    def names(self) -> list[str]:
        return sorted(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry({self.family!r}: {', '.join(self.names())})"


def build(registry: Registry[Any], spec: Mapping[str, Any] | str, **extra: Any) -> Any:
    """Instantiate a component from a config entry.

    ``spec`` is a registered name, ``{"name": <registered>, **kwargs}``, or
    ``{"_target_": "pkg.mod.Class", **kwargs}`` for a component outside the registry.
    ``extra`` keyword arguments (runtime objects such as the model) are passed on too.
    """
    if isinstance(spec, str):
        return registry.get(spec)(**extra)
    kwargs = {k: v for k, v in dict(spec).items()}
    if "_target_" in kwargs:
        kwargs.pop("name", None)
        return hydra.utils.instantiate(kwargs, **extra, _convert_="all")
    if "name" not in kwargs:
        raise KeyError(
            f"a {registry.family} entry needs 'name' (one of: {', '.join(registry.names())}) "
            f"or '_target_'; got keys {sorted(kwargs)}"
        )
    name = kwargs.pop("name")
    return registry.get(name)(**kwargs, **extra)


def resolve_factory(registry: Registry[Any], spec: Mapping[str, Any], where: str) -> Callable[..., Any]:
    """The class/function a config entry names (``name`` or ``_target_``), with a clear error."""
    if "_target_" in spec:
        try:
            return hydra.utils.get_object(spec["_target_"])
        except Exception as err:  # hydra wraps import errors in several types
            raise ConfigError(f"{where}._target_={spec['_target_']!r} cannot be imported: {err}") from None
    if "name" not in spec:
        raise ConfigError(
            f"{where} needs 'name' (one of: {', '.join(registry.names())}) or '_target_'; "
            f"got keys {sorted(spec)}"
        )
    try:
        return registry.get(spec["name"])
    except KeyError as err:
        raise ConfigError(f"{where}.name: {err.args[0]}") from None


def check_options(
    factory: Callable[..., Any], options: Iterable[str], where: str, runtime: Iterable[str] = ()
) -> None:
    """Fail naming the key when ``options`` holds a keyword the factory does not take.

    ``runtime`` names arguments supplied by code, not by the config (e.g. the muscle table).
    Factories that take ``**kwargs`` are not checked here (they validate themselves).
    """
    params = inspect.signature(factory).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    allowed = [
        n
        for n, p in params.items()
        if n not in set(runtime)
        and n != "self"
        and p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    ]
    for key in options:
        if key not in allowed:
            raise ConfigError(
                f"{where}: unknown option '{key}' for {getattr(factory, '__name__', factory)}; "
                f"allowed: {', '.join(allowed) or '(none)'}"
            )


# ------------------------------------------------------------------------------ stored configs
def is_code_key(key: object) -> bool:
    """Hydra's instantiation keys (``_target_``, ``_args_``, ``_partial_``, ``_recursive_``, ...)."""
    return isinstance(key, str) and len(key) > 2 and key.startswith("_") and key.endswith("_")


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= MAX_SHOWN else f"{text[: MAX_SHOWN - 3]}..."


def check_plain(
    tree: Any, source: str, code_keys: bool = False, references: bool = True, where: str = ""
) -> None:
    """Refuse what in ``tree`` could import or call code, naming ``source`` and the key.

    ``code_keys=True`` keeps ``_target_``-like keys as text (a checkpoint's config is only
    compared with the run's own, never built); ``references=False`` refuses every ``${`` (a
    resolved config must hold none: its consumers parse it again)."""
    if isinstance(tree, Mapping):
        for key, value in tree.items():
            name = f"{where}.{key}" if where else str(key)
            if not isinstance(key, str):
                _refuse(source, f"a key that is not a string ({name}: {type(key).__name__})")
            if is_code_key(key) and not code_keys:
                _refuse(source, f"an entry that names code: {name}={_shown(value)}")
            check_plain(value, source, code_keys, references, name)
    elif isinstance(tree, (list, tuple)):
        for i, value in enumerate(tree):
            check_plain(value, source, code_keys, references, f"{where}[{i}]")
    elif not isinstance(tree, PLAIN_LEAVES):
        _refuse(source, f"a value that is not plain data: {where}={type(tree).__name__}")
    elif isinstance(tree, str) and "${" in (NODE_REFERENCE.sub("", tree) if references else tree):
        _refuse(source, f"an interpolation other than a plain key reference: {where}={_shown(tree)}")


def _refuse(source: str, what: str) -> None:
    raise ConfigError(f"{source} stores a config with {what}; allowed: {ALLOWED_STORED}")


def read_stored_config(stored: Any, source: str, code_keys: bool = False) -> str:
    """A config stored in a file (YAML text or a mapping), checked to be data, its key references
    resolved: YAML text.

    Raises :class:`ConfigError` naming ``source`` (the file) and the key. ``code_keys``: see
    :func:`check_plain`."""
    from omegaconf import OmegaConf

    tree = _parse(stored, source)
    check_plain(tree, source, code_keys)
    try:
        tree = OmegaConf.to_container(OmegaConf.create(tree), resolve=True)
    except Exception as err:  # noqa: BLE001 - a reference to a missing key, a cycle, ...
        raise ConfigError(f"{source} stores a config whose references do not resolve: {_line(err)}") from None
    check_plain(tree, source, code_keys, references=False)  # an escaped reference is a bare one now
    return OmegaConf.to_yaml(OmegaConf.create(tree))


def _parse(stored: Any, source: str) -> dict[str, Any]:
    """The stored config as a plain tree, nothing resolved; a mapping is taken as it is."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(stored, Mapping):
        return dict(stored)
    if not isinstance(stored, str):
        raise ConfigError(f"{source} stores a config of type {type(stored).__name__}; allowed: YAML text")
    try:
        node = OmegaConf.create(stored)
    except Exception as err:  # noqa: BLE001 - yaml and OmegaConf raise many types on bad text
        raise ConfigError(f"{source} stores a config that is not YAML: {_line(err)}") from None
    if not isinstance(node, DictConfig):
        raise ConfigError(f"{source} stores a config that is a {type(node).__name__}; allowed: a mapping")
    return OmegaConf.to_container(node, resolve=False)


def _line(err: BaseException) -> str:
    return next((ln.strip() for ln in str(err).splitlines() if ln.strip()), type(err).__name__)


def _qualname(obj: Any) -> str:
    return f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', repr(obj))}"
