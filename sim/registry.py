"""Which task ``--robot NAME`` picks: the built-in tasks and those of installed packages.

A task is named by a ``"module:factory"`` string, resolved (imported and called) on first use,
so listing the names imports no simulator. A package adds its own robot and task without
editing robopfnn by declaring an entry point in the group :data:`ENTRY_POINT_GROUP`::

    [project.entry-points."robopfnn.tasks"]
    my-robot = "my_package.task:MyTask"

where ``MyTask()`` (any callable without arguments) returns a :class:`sim.task.Task`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, Any

from robopfnn.errors import ConfigError

if TYPE_CHECKING:
    from sim.task import Task

ENTRY_POINT_GROUP = "robopfnn.tasks"
"""Entry-point group of the tasks that installed packages add."""

BUILTIN: dict[str, str] = {
    "arm": "sim.arm.task:ArmReachTask",
    "quadruped": "sim.legged.task:quadruped_task",
    "biped": "sim.legged.task:biped_task",
}
"""The tasks robopfnn ships, by robot name."""

Factory = Callable[[], "Task[Any, Any, Any]"]

_REGISTERED: dict[str, str | Factory] = {}


def register(name: str, target: str | Factory) -> None:
    """Make ``target`` (a ``"module:factory"`` string or a factory) the task that
    ``--robot name`` picks, in this process (before the entry points and the built-ins)."""
    _REGISTERED[name] = target


def _targets() -> dict[str, str | Factory]:
    found: dict[str, str | Factory] = dict(BUILTIN)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep.value)
    found.update(_REGISTERED)
    return found


def task_names() -> tuple[str, ...]:
    """Names of every task there is (built in, installed by entry point, registered), sorted;
    imports none of them."""
    return tuple(sorted(_targets()))


def resolve(target: str) -> Factory:
    """The object a ``"module:attr.attr"`` string names.

    Raises:
        ConfigError: the string is malformed, or its module or attribute does not import.
    """
    module, sep, attr = target.partition(":")
    if not sep or not module or not attr:
        raise ConfigError(f"task target {target!r} is not 'module:factory'")
    try:
        obj: Any = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"task target {target!r} does not import: {exc}") from exc
    if not callable(obj):
        raise ConfigError(f"task target {target!r} is not callable")
    return obj


def task_for(name: str) -> Task[Any, Any, Any]:
    """The task ``name`` picks, made afresh.

    Raises:
        ConfigError: no task of that name, or its target does not give a task.
    """
    from sim.task import Task

    targets = _targets()
    if name not in targets:
        known = ", ".join(sorted(targets)) or "none"
        raise ConfigError(f"no task for robot {name!r}; tasks exist for: {known}")
    target = targets[name]
    factory = resolve(target) if isinstance(target, str) else target
    task = factory()
    if not isinstance(task, Task):
        raise ConfigError(f"task {name!r} ({target!r}) made a {type(task).__name__}, not a Task")
    return task
