"""One small registry shared by every pluggable component family.

A family (reward terms, metabolic models, pathologies, surrogate losses, optimisers) is one
``Registry``; a component joins it with the ``@REGISTRY.register("name")`` decorator and is
found again by name. Config files name a registered component (``name: hei``) or point at any
importable class with ``_target_`` (see :func:`build`), so a user's own module plugs in without
editing exoplore.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Iterator, Mapping
from typing import Any, Generic, TypeVar

import hydra.utils

from exoplore.config import ConfigError

T = TypeVar("T")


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


def _qualname(obj: Any) -> str:
    return f"{getattr(obj, '__module__', '?')}.{getattr(obj, '__qualname__', repr(obj))}"
