"""Name -> factory registries: what the CLI, the benchmark and the docs list and build from.

A factory is registered either as an object (the decorator `Registry.register`,
or `Registry.add`) or by where it lives, ``"package.module:attribute"``
(`Registry.add_lazy`), in which case its module is imported only when the
factory is first asked for: listing names and summaries imports nothing.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar, cast

from vlctrl.errors import ConfigError

__all__ = ["Registry", "load_object"]

F = TypeVar("F", bound=Callable[..., object])


def load_object(path: str) -> object:
    """The object at ``"package.module:attribute"`` (ConfigError naming what is missing)."""
    module_name, sep, attribute = path.partition(":")
    if not sep or not module_name or not attribute:
        raise ConfigError(f"{path!r} is not of the form MODULE:NAME")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"cannot import module {module_name!r}: {exc}") from None
    target: object = module
    for part in attribute.split("."):
        try:
            target = getattr(target, part)
        except AttributeError:
            raise ConfigError(f"module {module_name!r} has no attribute {attribute!r}") from None
    return target


class Registry(Generic[F]):
    """An ordered mapping of names to factories with a registering decorator.

    Args:
        kind: What is registered ("controller", "trajectory"), for messages.
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._factories: dict[str, F | str] = {}
        self._summaries: dict[str, str] = {}

    def add(self, name: str, factory: F | str, summary: str) -> None:
        """Register ``factory`` (or its ``"module:attribute"`` path) as ``name``."""
        if name in self._factories:
            raise ConfigError(f"{self.kind} {name!r} is registered twice")
        self._factories[name] = factory
        self._summaries[name] = summary

    def add_lazy(self, name: str, path: str, summary: str) -> None:
        """Register the factory at ``"module:attribute"``, imported when first asked for."""
        self.add(name, path, summary)

    def register(self, name: str, summary: str) -> Callable[[F], F]:
        """Decorator registering ``factory`` under ``name`` with a one-line summary."""

        def decorate(factory: F) -> F:
            self.add(name, factory, summary)
            return factory

        return decorate

    def get(self, name: str) -> F:
        """The factory registered as ``name``; ConfigError listing the valid names if none."""
        try:
            factory = self._factories[name]
        except KeyError:
            raise ConfigError(
                f"unknown {self.kind} {name!r} (valid: {', '.join(self._factories)})"
            ) from None
        if isinstance(factory, str):
            loaded = load_object(factory)
            if not callable(loaded):
                raise ConfigError(f"{self.kind} {name!r}: {factory} is not callable")
            factory = cast(F, loaded)
            self._factories[name] = factory
        return factory

    def summary(self, name: str) -> str:
        """The one-line description given at registration."""
        return self._summaries[name]

    def names(self) -> tuple[str, ...]:
        """Registered names in registration order."""
        return tuple(self._factories)

    def __contains__(self, name: object) -> bool:
        return name in self._factories

    def __iter__(self) -> Iterator[str]:
        return iter(self._factories)
