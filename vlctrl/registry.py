"""Name -> factory registries, filled where each controller or trajectory is defined.

The CLI, the benchmark and the docs list controllers and trajectories from
these, so adding one is writing it and decorating it, nothing else.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from vlctrl.errors import ConfigError

__all__ = ["Registry"]

F = TypeVar("F", bound=Callable[..., object])


class Registry(Generic[F]):
    """An ordered mapping of names to factories with a registering decorator.

    Args:
        kind: What is registered ("controller", "trajectory"), for messages.
    """

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._factories: dict[str, F] = {}
        self._summaries: dict[str, str] = {}

    def register(self, name: str, summary: str) -> Callable[[F], F]:
        """Decorator registering ``factory`` under ``name`` with a one-line summary."""

        def decorate(factory: F) -> F:
            if name in self._factories:
                raise ValueError(f"{self.kind} {name!r} is registered twice")
            self._factories[name] = factory
            self._summaries[name] = summary
            return factory

        return decorate

    def get(self, name: str) -> F:
        """The factory registered as ``name``; ConfigError listing the valid names if none."""
        try:
            return self._factories[name]
        except KeyError:
            raise ConfigError(
                f"unknown {self.kind} {name!r} (valid: {', '.join(self._factories)})"
            ) from None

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
