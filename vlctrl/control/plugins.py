"""Controllers from outside the package: ``MODULE:NAME`` paths and the ``vlctrl.controllers`` group.

A controller need not live in vlctrl. Wherever a controller name is taken
(``--controller``, ``controller = ...`` in a scenario or bench file,
``vlctrl tune``), ``MODULE:NAME`` names an object in an importable module:

- a `vlctrl.control.base.Controller` subclass, built as ``NAME(context)``
  with the run's `vlctrl.control.base.ControllerContext`;
- or a function taking that context and returning a ``Controller``, marked as
  such with `makes_controller` (any other object a path names is refused by
  name, and never called: ``builtins:print`` is not a controller).

A path is imported only when the user asks for it: named on the command line
(``--controller``) or from Python, or, for a path that a file names (a scenario
or bench file), with ``--allow-imports`` (``allow_imports=True``). A log's
scenario is read without importing anything (`vlctrl inspect`).

Installed packages plug in by name through the entry-point group
`ENTRY_POINT_GROUP` (``[project.entry-points."vlctrl.controllers"]`` in their
pyproject.toml, ``my-controller = "my_package.module:MyController"``); the
registry (`vlctrl.control.registry`) lists them without importing them.

What an outside controller declares about its gains is read off the object
itself, so that it is tuned and benchmarked like a built-in one:

- ``gain_space``: a `vlctrl.scenario.gains.GainSpace` naming its two main gains
  (``Gains.kp``, ``Gains.ki``), their units and the grid ``vlctrl tune`` sweeps;
- ``tuned_gains``: a `vlctrl.scenario.specs.Gains`, its ``tuned`` set.

They are added to `vlctrl.scenario.gains.GAIN_SPACES` and ``TUNED_GAINS``
under the controller's name when it is first resolved (`declare_gains`).
"""

from __future__ import annotations

import inspect
import typing
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from vlctrl.control.base import Controller, ControllerContext
from vlctrl.errors import ConfigError
from vlctrl.registry import load_object
from vlctrl.scenario.gains import GAIN_SPACES, TUNED_GAINS, GainSpace
from vlctrl.scenario.specs import Gains

__all__ = [
    "ENTRY_POINT_GROUP",
    "FACTORY_MARK",
    "ControllerFactory",
    "as_factory",
    "declare_gains",
    "entry_point_controllers",
    "is_controller_path",
    "load_controller_path",
    "makes_controller",
    "object_path",
]

ENTRY_POINT_GROUP = "vlctrl.controllers"

ControllerFactory = Callable[[ControllerContext], Controller]

FACTORY_MARK = "__vlctrl_makes_controller__"

F = typing.TypeVar("F", bound=Callable[..., Any])


def makes_controller(factory: F) -> F:
    """Mark a function as a controller factory, so that ``--controller MODULE:NAME`` may call it.

    ``@vlctrl.makes_controller`` above ``def my_factory(context) -> Controller``.
    A class needs no mark: a `Controller` subclass is one by its type.
    """
    setattr(factory, FACTORY_MARK, True)
    return factory


def is_controller_path(name: str) -> bool:
    """Whether ``name`` is a ``MODULE:NAME`` path rather than a registered name."""
    return ":" in name


def entry_point_controllers() -> list[tuple[str, str, str]]:
    """``(name, "module:attribute", distribution)`` of each installed plug-in, by name.

    Reads the installed packages' metadata only: no plug-in is imported.
    """
    from importlib.metadata import entry_points

    found = []
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        dist = getattr(entry, "dist", None)
        found.append((entry.name, entry.value, dist.name if dist is not None else "?"))
    return sorted(found)


def as_factory(target: object, where: str) -> ControllerFactory:
    """``target`` (a Controller subclass or a factory) as a factory; ConfigError if neither."""
    target = typing.get_origin(target) or target  # NDArray[...], list[int]: their class
    if inspect.isclass(target):
        if not issubclass(target, Controller):
            raise ConfigError(
                f"{where}: class {target.__name__} is not a vlctrl.Controller subclass"
            )
        if inspect.isabstract(target):
            missing = ", ".join(sorted(getattr(target, "__abstractmethods__", ())))
            raise ConfigError(f"{where}: class {target.__name__} does not implement {missing}")
        _check_takes_context(target, f"{where}: class {target.__name__}")
    elif isinstance(target, Controller):
        raise ConfigError(
            f"{where}: a Controller instance is not a factory "
            "(name its class, or pass the instance to vlctrl.run(controller=...))"
        )
    elif not callable(target):
        raise ConfigError(f"{where}: {target!r} is neither a Controller subclass nor callable")
    else:
        _check_takes_context(target, f"{where}: {getattr(target, '__name__', repr(target))}")
    return _Checked(target, where)


def _check_takes_context(target: Callable[..., Any], what: str) -> None:
    """ConfigError unless ``target`` can be called with one positional argument (the context)."""
    try:
        signature = inspect.signature(target)
    except (TypeError, ValueError):  # a builtin without a signature: let the call decide
        return
    try:
        signature.bind(None)
    except TypeError:
        raise ConfigError(
            f"{what} must take one argument, the ControllerContext (it takes {signature})"
        ) from None


class _Checked:
    """A factory whose product is checked to be a `Controller`, failing in one line if not."""

    def __init__(self, factory: Callable[..., Any], where: str) -> None:
        self.factory = factory
        self.where = where
        for key in ("gain_space", "tuned_gains"):
            if hasattr(factory, key):
                setattr(self, key, getattr(factory, key))

    def __call__(self, context: ControllerContext) -> Controller:
        controller = self.factory(context)
        if not isinstance(controller, Controller):
            raise ConfigError(
                f"{self.where} returned {type(controller).__name__}, not a vlctrl.Controller"
            )
        return controller


_LOADED: dict[str, ControllerFactory] = {}


def load_controller_path(path: str) -> ControllerFactory:
    """The factory at ``"module:NAME"``, its gains declared under ``path`` (`declare_gains`).

    Raises:
        ConfigError: the module cannot be imported, has no such name, or it is
            neither a Controller subclass nor a factory (one line, naming which).
    """
    factory = _LOADED.get(path)
    if factory is None:
        module, _, attribute = path.partition(":")
        if not module or not attribute:
            raise ConfigError(f"controller {path!r} is not of the form MODULE:NAME")
        target = load_object(path)
        kind = typing.get_origin(target) or target  # NDArray[...], list[int]: their class
        if not inspect.isclass(kind) and not getattr(target, FACTORY_MARK, False):
            raise ConfigError(
                f"controller {path}: a {type(target).__name__} is neither a vlctrl.Controller "
                "subclass nor a function marked @vlctrl.makes_controller (not called)"
            )
        factory = as_factory(target, f"controller {path}")
        declare_gains(path, target)
        _LOADED[path] = factory
    return factory


def declare_gains(name: str, target: object) -> None:
    """Record what ``target`` declares of its gains (``gain_space``, ``tuned_gains``) as ``name``'s.

    A built-in controller's entries are never replaced.
    """
    space = getattr(target, "gain_space", None)
    if space is not None:
        if not isinstance(space, GainSpace):
            raise ConfigError(
                f"controller {name}: gain_space must be a vlctrl.scenario.gains.GainSpace, "
                f"got {type(space).__name__}"
            )
        GAIN_SPACES.setdefault(name, space)
    tuned = getattr(target, "tuned_gains", None)
    if tuned is not None:
        if not isinstance(tuned, Gains):
            raise ConfigError(
                f"controller {name}: tuned_gains must be a vlctrl.Gains, got {type(tuned).__name__}"
            )
        TUNED_GAINS.setdefault(name, replace(tuned, name="tuned"))


def object_path(target: object) -> str:
    """``"module:QualName"`` of a class, function or instance (of its class), for records."""
    kind = target if inspect.isclass(target) or inspect.isroutine(target) else type(target)
    return f"{getattr(kind, '__module__', '?')}:{getattr(kind, '__qualname__', repr(kind))}"
