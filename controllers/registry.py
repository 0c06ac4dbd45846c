"""Controller names -> classes, with their capabilities, and the one builder.

The built-in laws are registered here; a third-party package adds its own through the
entry-point group ``swdelay.controllers``, e.g. in its ``pyproject.toml``::

    [project.entry-points."swdelay.controllers"]
    mylaw = "mypkg.laws:MyLaw"

after which ``mylaw`` is a valid ``controller.type`` in a scenario, ``--controller mylaw``
on the command line and a controller of a batch. The class derives from
:class:`controllers.base.Controller` and defines ``from_inputs`` (see
``docs/controllers.md``). Built-in names cannot be taken by an entry point.

Everything that turns a controller name into a controller (scenarios, benchmarks, tests)
calls :func:`build`; everything that asks what a law needs reads its :class:`Entry`.
"""

from __future__ import annotations

import difflib
import importlib.metadata
import logging
from dataclasses import dataclass

from controllers.base import Controller
from controllers.exact import ExactPredictor
from controllers.predictors import (
    AveragePredictor,
    AveragingPredictor,
    SingleModePredictor,
    StateFeedback,
)
from controllers.protocol import ControllerInputs, ControllerProtocol
from swdelay.errors import ConfigurationError

__all__ = ["ENTRY_POINT_GROUP", "BUILTIN", "Entry", "names", "get", "build", "uses_dwell_time"]

log = logging.getLogger(__name__)

#: The entry-point group third-party controllers register in.
ENTRY_POINT_GROUP = "swdelay.controllers"

#: The built-in laws, in the order they are listed to users.
BUILTIN: dict[str, type[Controller]] = {
    cls.name: cls for cls in (AveragePredictor, AveragingPredictor, ExactPredictor,
                              StateFeedback, SingleModePredictor)
}


@dataclass(frozen=True)
class Entry:
    """A registered controller: its name, class and where it came from.

    The capability flags are the class attributes of :class:`controllers.base.Controller`
    (``uses_dwell_time``, ``needs_signal``, ``needs_averages``, ``needs_mode``,
    ``needs_delay``, ``histories``, ``discretizations``).
    """

    name: str
    cls: type
    source: str = "swdelay"

    @property
    def uses_dwell_time(self) -> bool:
        """tau follows (5)-(6); ``use_dwell_time`` and ``signal.tau_d`` apply."""
        return bool(getattr(self.cls, "uses_dwell_time", False))

    @property
    def needs_signal(self) -> bool:
        """The law looks ahead in the switching signal."""
        return bool(getattr(self.cls, "needs_signal", False))

    @property
    def needs_averages(self) -> bool:
        """The law needs (A_bar, B_bar, K_bar) of (8)-(9)."""
        return bool(getattr(self.cls, "needs_averages", False))

    @property
    def needs_mode(self) -> bool:
        """The law needs a fixed mode number (``controller.mode``)."""
        return bool(getattr(self.cls, "needs_mode", False))

    @property
    def needs_delay(self) -> bool:
        """The law compensates a delay D_c (a multiple of h)."""
        return bool(getattr(self.cls, "needs_delay", True))

    @property
    def histories(self) -> tuple[str, ...]:
        """The supported ``history`` alignments."""
        return tuple(getattr(self.cls, "histories", ("own",)))

    @property
    def discretizations(self) -> tuple[str, ...]:
        """The supported ``discretization`` values."""
        return tuple(getattr(self.cls, "discretizations", ("exact",)))

    def check(self, discretization: str, history: str) -> list[str]:
        """Problems of using this law with ``discretization`` and ``history`` ([] if none)."""
        problems = []
        if discretization not in self.discretizations:
            problems.append(f"controller.discretization: {discretization!r} is not supported "
                            f"by {self.name!r} (supported: "
                            f"{', '.join(map(repr, self.discretizations))})")
        if history not in self.histories:
            problems.append(f"controller.history: {history!r} is not supported by "
                            f"{self.name!r} (supported: {', '.join(map(repr, self.histories))})")
        return problems


def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    """The group's entry points by name, the built-in names left out (with a log line)."""
    found = {}
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in BUILTIN:
            log.warning("entry point %s = %r ignored: %r is a built-in controller",
                        ep.name, ep.value, ep.name)
        else:
            found.setdefault(ep.name, ep)
    return found


def names() -> tuple[str, ...]:
    """Every controller name: the built-in ones, then the entry points' (sorted).

    The entry points are listed, not imported.
    """
    return (*BUILTIN, *sorted(_entry_points()))


def get(name: str) -> Entry:
    """The :class:`Entry` of ``name``, importing a third-party class on demand.

    Raises
    ------
    ConfigurationError
        One line naming ``name``, the valid names and the closest one, when ``name`` is
        not registered; or naming the entry point when its class cannot be loaded.
    """
    if isinstance(name, str) and name in BUILTIN:
        return Entry(name, BUILTIN[name])
    eps = _entry_points()
    ep = eps.get(name) if isinstance(name, str) else None
    if ep is None:
        known = [*BUILTIN, *sorted(eps)]
        close = difflib.get_close_matches(str(name), known, n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigurationError(f"controller.type: {name!r} is not one of "
                                 f"{', '.join(map(repr, known))}{hint}")
    try:
        cls = ep.load()
    except Exception as exc:  # any error of third-party code: report it in one line
        raise ConfigurationError(f"controller.type: {name!r} (entry point {ep.value!r}) "
                                 f"cannot be loaded: {type(exc).__name__}: {exc}") from None
    if not (isinstance(cls, type) and callable(getattr(cls, "from_inputs", None))):
        raise ConfigurationError(f"controller.type: {name!r} (entry point {ep.value!r}) is "
                                 "not a controller class with from_inputs()")
    dist = getattr(ep, "dist", None)
    return Entry(name, cls, getattr(dist, "name", None) or ep.value)


def build(name: str, inputs: ControllerInputs) -> ControllerProtocol:
    """Build the controller ``name`` from ``inputs`` (the one controller factory).

    Parameters
    ----------
    name : str
        A name of :func:`names`.
    inputs : ControllerInputs
        What the law may use; ``averages`` and ``signal`` must be given when the
        entry's ``needs_averages`` / ``needs_signal`` say so.

    Raises
    ------
    ConfigurationError
        For an unknown name, a discretization or history the law does not support, or
        a built object that does not satisfy :class:`ControllerProtocol`.
    """
    entry = get(name)
    problems = entry.check(inputs.discretization, inputs.history)
    if problems:
        raise ConfigurationError(problems)
    controller = entry.cls.from_inputs(inputs)
    if not isinstance(controller, ControllerProtocol):
        raise ConfigurationError(f"controller.type: {name!r}: {entry.cls.__name__}."
                                 "from_inputs() did not return a controller (it needs "
                                 "__call__, reset, tau, prediction, n_states, n_inputs, h, "
                                 "delay)")
    return controller


def uses_dwell_time(name: str) -> bool:
    """Whether the law ``name`` has a ``use_dwell_time`` switch (False for unknown names).

    Unknown names give False rather than an error so that records of a third-party law
    that is no longer installed can still be labelled.
    """
    try:
        return get(name).uses_dwell_time
    except ConfigurationError:
        return False
