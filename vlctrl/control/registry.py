"""The registry of controllers: every controller ``--controller`` accepts, by name.

A factory takes the run's `ControllerContext` and returns a fresh
`vlctrl.control.base.Controller`. The built-in controllers are named here
with where their factories live, and each module is imported only when its
controller is made, so listing the controllers (``vlctrl list``, the
scenario loader's name check) imports none of them.

Beside the built-ins: controllers of installed packages (the entry-point
group ``vlctrl.controllers``, found on first use and as lazy as the
built-ins), controllers registered at run time (`register_controller`), and
``MODULE:NAME`` paths to a class or factory anywhere importable
(`vlctrl.control.plugins`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

from vlctrl.control.base import Controller, ControllerContext
from vlctrl.control.plugins import (
    as_factory,
    declare_gains,
    entry_point_controllers,
    is_controller_path,
    load_controller_path,
)
from vlctrl.errors import ConfigError
from vlctrl.registry import Registry

__all__ = [
    "BUILT_IN",
    "CONTROLLERS",
    "ControllerFactory",
    "check_controller",
    "check_controller_name",
    "controller_factory",
    "controller_names",
    "make_controller",
    "outside_controllers",
    "plugin_names",
    "refused_import",
    "register_controller",
]

ControllerFactory = Callable[[ControllerContext], Controller]

# (name, factory as "module:attribute", one-line summary), in the order `vlctrl list` shows.
BUILT_IN: tuple[tuple[str, str, str], ...] = (
    (
        "virtual-link",
        "vlctrl.controller:virtual_link",
        "the paper's: PI on tip velocity, virtual 2-link Jacobian map",
    ),
    (
        "jacobian-transpose",
        "vlctrl.control.baselines.jacobian_transpose:jacobian_transpose",
        "the paper's tip PI mapped by the real arm's Jacobian transpose",
    ),
    (
        "virtual-link-posture",
        "vlctrl.control.baselines.virtual_link_posture:virtual_link_posture",
        "the paper's virtual-link law plus a null-space posture term (stops the drift)",
    ),
    (
        "resolved-rate",
        "vlctrl.control.baselines.resolved_rate:resolved_rate",
        "pseudoinverse joint-velocity reference (feed-forward + position term), joint servo",
    ),
    (
        "damped-least-squares",
        "vlctrl.control.baselines.damped_least_squares:damped_least_squares",
        "resolved-rate with a damped least-squares inverse (damping option)",
    ),
    (
        "operational-space",
        "vlctrl.control.baselines.operational_space:operational_space",
        "task-space PD + feed-forward through MuJoCo's M and bias forces",
    ),
    (
        "mink",
        "vlctrl.control.baselines.mink_ik:mink_controller",
        "mink differential IK (daqp) into joint targets, joint servo",
    ),
)

CONTROLLERS: Registry[ControllerFactory] = Registry("controller")
for _name, _path, _summary in BUILT_IN:
    CONTROLLERS.add_lazy(_name, _path, _summary)

_PLUGINS: list[str] = []  # names of the installed plug-ins, once looked for


@functools.cache
def _discover() -> None:
    """Register the ``vlctrl.controllers`` entry points (once; a taken name is skipped)."""
    for name, path, dist in entry_point_controllers():
        if name in CONTROLLERS or is_controller_path(name):
            continue
        CONTROLLERS.add_lazy(name, path, f"plug-in from {dist} ({path})")
        _PLUGINS.append(name)


def controller_names() -> tuple[str, ...]:
    """Every registered controller name: built-ins, installed plug-ins, run-time registrations."""
    _discover()
    return CONTROLLERS.names()


def plugin_names() -> tuple[str, ...]:
    """The names registered from the ``vlctrl.controllers`` entry points of installed packages."""
    _discover()
    return tuple(_PLUGINS)


def register_controller(name: str, factory: ControllerFactory | str, summary: str) -> None:
    """Register ``factory`` (a Controller subclass, a factory, or ``"module:NAME"``) as ``name``.

    Its ``gain_space`` and ``tuned_gains``, if it declares them, become ``name``'s
    (`vlctrl.control.plugins`). The registration lasts for this process (and
    the worker processes it forks).

    Raises:
        ConfigError: the name is taken or contains ``:``, or ``factory`` is not one.
    """
    _discover()
    if not isinstance(name, str) or not name.strip() or is_controller_path(name):
        raise ConfigError(f"a controller name must be a non-empty string without ':', got {name!r}")
    if name in CONTROLLERS:
        raise ConfigError(f"controller {name!r} is already registered")
    if not isinstance(summary, str):
        raise ConfigError(f"controller {name}: summary must be a string, got {summary!r}")
    if isinstance(factory, str):
        CONTROLLERS.add_lazy(name, factory, summary)
        return
    declare_gains(name, factory)
    CONTROLLERS.add(name, as_factory(factory, f"controller {name}"), summary)


def controller_factory(name: str, *, imports_allowed: bool = False) -> ControllerFactory:
    """The factory of a registered name or of a ``MODULE:NAME`` path; ConfigError if neither.

    Args:
        name: A registered name (built-in, installed plug-in, `register_controller`), or a path.
        imports_allowed: Whether a path's module may be imported: the user named it
            (``--controller``, a keyword), or opted in to what a file names
            (``--allow-imports``). Without it a path is refused, unimported.
    """
    _discover()
    if name not in CONTROLLERS and is_controller_path(name):
        if not imports_allowed:
            raise ConfigError(refused_import(name))
        return load_controller_path(name)
    factory = CONTROLLERS.get(name)  # ConfigError listing the names for an unknown one
    if name not in BUILT_IN_NAMES:
        declare_gains(name, factory)
    return factory


def refused_import(path: str) -> str:
    """Why a ``MODULE:NAME`` that a file names is not imported, and how to ask for it."""
    module = path.partition(":")[0]
    return (
        f"controller {path!r} is code (module {module!r}); vlctrl imports a module that a file "
        "names only when asked: give --allow-imports (allow_imports=True from Python), or name "
        f"it yourself with --controller {path}"
    )


def check_controller(name: object, where: str = "", *, imports_allowed: bool = False) -> str:
    """``name`` if it names a controller (a ``MODULE:NAME`` path is imported to be sure).

    Args:
        name: The name to check.
        where: What the name came from, prefixed to an error.
        imports_allowed: Whether a path may be imported (`controller_factory`); without
            it a path is refused before anything is imported.

    Raises:
        ConfigError: prefixed by ``where``: not a string, unknown, not importable, or a
            path that may not be imported.
    """
    prefix = f"{where} " if where else ""
    if not isinstance(name, str):
        raise ConfigError(f"{prefix}controller name must be a string, got {name!r}")
    names = controller_names()
    if name in BUILT_IN_NAMES:
        return name
    if name in names or is_controller_path(name):  # imported, so that its gains are declared
        try:
            controller_factory(name, imports_allowed=imports_allowed)
        except ConfigError as exc:
            raise ConfigError(f"{prefix}{exc}") from None
        return name
    raise ConfigError(
        f"{prefix}unknown controller {name!r} (valid: {', '.join(names)}, or MODULE:NAME)"
    )


def check_controller_name(name: object, where: str = "", *, imports_allowed: bool = False) -> str:
    """``name`` if it is a controller's name or a ``MODULE:NAME`` path, importing nothing.

    For what vlctrl reads but must not act on (a log's scenario, `vlctrl inspect`):
    a path is taken as written, its module never imported, whatever ``imports_allowed``
    says (it is taken only to fit `vlctrl.scenario.loading.Registries`).

    Raises:
        ConfigError: prefixed by ``where``: not a string, or neither a known name nor a path.
    """
    prefix = f"{where} " if where else ""
    if not isinstance(name, str):
        raise ConfigError(f"{prefix}controller name must be a string, got {name!r}")
    names = controller_names()
    if name in names or is_controller_path(name):
        return name
    raise ConfigError(
        f"{prefix}unknown controller {name!r} (valid: {', '.join(names)}, or MODULE:NAME)"
    )


def outside_controllers(
    names: object, where: str = "", *, imports_allowed: bool = False
) -> tuple[str, ...]:
    """The ``MODULE:NAME`` entries of a list of controller names, each checked to import.

    Anything that is not a list of strings is left for the caller to refuse.
    Without ``imports_allowed`` a path is refused, unimported (`controller_factory`).
    """
    if not isinstance(names, list | tuple):
        return ()
    paths = [n for n in names if isinstance(n, str) and is_controller_path(n)]
    prefix = f"{where}:" if where else ""
    return tuple(check_controller(p, prefix, imports_allowed=imports_allowed) for p in paths)


def make_controller(context: ControllerContext) -> Controller:
    """A fresh controller for ``context``; ConfigError for an unknown name or a bad factory."""
    spec = context.spec
    controller = controller_factory(spec.name, imports_allowed=spec.imports_allowed)(context)
    if not isinstance(controller, Controller):
        raise ConfigError(
            f"controller {context.spec.name}: its factory returned "
            f"{type(controller).__name__}, not a vlctrl.Controller"
        )
    return controller


BUILT_IN_NAMES = frozenset(name for name, _, _ in BUILT_IN)
