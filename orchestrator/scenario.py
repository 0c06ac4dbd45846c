"""Scenario files: one frozen dataclass tree, loaded from TOML and validated as a whole.

A scenario fixes the plant (1), the design of the gains and average matrices (8)-(9), the
controller, the switching signal and the time grid. Every problem in a file is reported at
once, each by its TOML path (``plant.modes[2].B: 3 rows, expected 2``; ``[[plant.modes]]``
tables are numbered from 1, like the modes). ``--set key=value`` overrides are typed by the
same schema. See ``orchestrator/scenarios/paper.toml`` for a complete example.

The parts: :mod:`orchestrator.scenario_schema` (the keys and their kinds),
:mod:`orchestrator.scenario_sections` (each section's dataclass and validation),
:mod:`orchestrator.overrides` (the ``--set`` language); this module holds
:class:`Scenario` and where scenarios come from (a path or a shipped name). The names of
those modules that callers use are importable from here too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.overrides import apply_overrides, parse_override
from orchestrator.scenario_schema import AVERAGES, INTEGRATORS, SCHEMA
from orchestrator.scenario_sections import (
    ControllerConfig,
    DesignConfig,
    LqrConfig,
    Matrix,
    Mode,
    PlantConfig,
    SignalConfig,
    SimulationConfig,
    build_sections,
    make_signal,
)
from orchestrator.signals import SwitchingSignal
from swdelay.errors import ConfigurationError
from swdelay.validation import Problems

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

__all__ = ["AVERAGES", "INTEGRATORS", "SCHEMA", "ControllerConfig", "DesignConfig",
           "LqrConfig", "Matrix", "Mode", "PlantConfig", "Scenario", "SignalConfig",
           "SimulationConfig", "apply_overrides", "check", "parse_override", "read_toml",
           "resolve_source", "shipped_names"]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario. Build it with :meth:`load`, :meth:`from_dict` or :meth:`from_toml`.

    ``base_dir`` is the folder relative ``signal.file`` paths resolve against.
    """

    plant: PlantConfig
    design: DesignConfig
    controller_config: ControllerConfig
    signal_config: SignalConfig
    simulation: SimulationConfig
    name: str = ""
    description: str = ""
    base_dir: str | None = dataclasses.field(default=None, compare=False)

    # -- loading ----------------------------------------------------------------------

    @classmethod
    def load(cls, source, overrides: Iterable[str] | Mapping[str, Any] | None = None
             ) -> Scenario:
        """Load a scenario from a TOML path or a shipped name (``"paper"``).

        Parameters
        ----------
        source : str or path-like
            A file path, or the name of a file in ``orchestrator/scenarios``.
        overrides : iterable of "key=value" strings, or a mapping key -> value
            Applied before validation (see :func:`apply_overrides`).
        """
        path = resolve_source(source)
        raw = read_toml(path)
        if overrides:
            raw = apply_overrides(raw, overrides)
        scenario = cls.from_dict(raw, base_dir=path.parent)
        return dataclasses.replace(scenario, name=scenario.name or path.stem)

    @classmethod
    def from_toml(cls, text: str, base_dir=None) -> Scenario:
        """Parse and validate TOML text."""
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigurationError(f"TOML syntax: {exc}") from None
        return cls.from_dict(raw, base_dir=base_dir)

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], base_dir=None) -> Scenario:
        """Validate a nested dict (the parsed TOML); raise one error listing every problem."""
        problems = Problems()
        sections = build_sections(raw, problems, None if base_dir is None else Path(base_dir))
        problems.raise_if_any()
        return cls(*sections, base_dir=None if base_dir is None else str(base_dir))

    def to_dict(self) -> dict[str, Any]:
        """The scenario as a TOML-shaped dict (lists, no None values); round-trips."""
        out = {"name": self.name, "description": self.description}
        for key, section in (("plant", self.plant), ("design", self.design),
                             ("controller", self.controller_config), ("signal", self.signal_config),
                             ("simulation", self.simulation)):
            out[key] = _plain(dataclasses.asdict(section))
        return {k: v for k, v in out.items() if v not in ("", None)}

    def with_overrides(self, overrides: Iterable[str] | Mapping[str, Any]) -> Scenario:
        """Return a new, re-validated scenario with ``key=value`` overrides applied."""
        raw = apply_overrides(self.to_dict(), overrides)
        return Scenario.from_dict(raw, base_dir=self.base_dir)

    # -- builders ---------------------------------------------------------------------

    @property
    def n_states(self) -> int:
        return self.plant.dims[0]

    @property
    def n_inputs(self) -> int:
        return self.plant.dims[1]

    @property
    def n_modes(self) -> int:
        return self.plant.dims[2]

    @property
    def controller_delay(self) -> float:
        """D_c: ``controller.delay`` or the plant's D."""
        delay = self.controller_config.delay
        return self.plant.D if delay is None else delay

    def plant_spec(self):
        """The :class:`fmus.spec.PlantSpec` of the plant (1) with this integrator."""
        from fmus.spec import PlantSpec

        return PlantSpec(self.plant.A, self.plant.B, self.plant.D, x0=np.array(self.plant.x0),
                         u_history=np.array(self.plant.u_history),
                         integrator=self.simulation.integrator,
                         max_state_norm=self.plant.max_state_norm)

    def signal(self) -> SwitchingSignal:
        """The switching signal (file, explicit, or drawn from ``signal.random`` as seed)."""
        return make_signal(self.signal_config, self.n_modes, self.simulation, self.base_dir)

    def gains(self) -> np.ndarray:
        """Mode gains K_i, shape (p, m, n), for u = +K x (poles, LQR or explicit)."""
        from controllers import design

        d, A, B = self.design, self.plant.A, self.plant.B
        if d.K is not None:
            return np.array(d.K, dtype=float).reshape(self.n_modes, self.n_inputs,
                                                      self.n_states)
        if d.lqr is not None:
            return design.lqr_gains(A, B, np.array(d.lqr.Q), np.array(d.lqr.R))
        poles = np.array([[complex(v) for v in np.atleast_1d(row)] for row in
                          np.atleast_2d(np.array(d.poles, dtype=object))])
        return design.place_gains(A, B, poles[0] if len(poles) == 1 else poles)

    def averages(self, K: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_bar, B_bar, K_bar): explicit values where given, else (8)-(9) or the mean."""
        from controllers import design

        d = self.design
        K = self.gains() if K is None else K
        n, m, _ = self.plant.dims

        def pick(explicit, stack, shape):
            if explicit is not None:
                return np.array(explicit, dtype=float).reshape(shape)
            if d.average == "mean":
                return design.elementwise_mean(stack)
            return design.average_matrices(stack, d.norm)[0]

        return (pick(d.A_bar, self.plant.A, (n, n)), pick(d.B_bar, self.plant.B, (n, m)),
                pick(d.K_bar, K, (m, n)))

    def controller(self, type: str | None = None, *, use_dwell_time: bool | None = None,
                   signal: SwitchingSignal | None = None):
        """Return the controller of this scenario, built by :func:`controllers.registry.build`.

        Parameters
        ----------
        type : str, optional
            Overrides ``controller.type``: a built-in law ("U1", "U2", "exact",
            "state-feedback", "single-mode") or one registered through the entry-point
            group ``swdelay.controllers``.
        use_dwell_time : bool, optional
            Overrides ``controller.use_dwell_time``.
        signal : SwitchingSignal, optional
            The signal a look-ahead law such as the exact predictor (18) uses (default
            :meth:`signal`).

        Notes
        -----
        Only what the law's registry entry asks for is computed: the averages (8)-(9)
        (which may solve a convex problem) for ``needs_averages``, the signal for
        ``needs_signal``.
        """
        from controllers import registry
        from controllers.protocol import ControllerInputs

        c = self.controller_config
        entry = registry.get(c.type if type is None else type)
        dwell = c.use_dwell_time if use_dwell_time is None else use_dwell_time
        K = self.gains()
        inputs = ControllerInputs(
            A=self.plant.A, B=self.plant.B, K=K, h=self.simulation.h,
            delay=self.controller_delay, discretization=c.discretization, history=c.history,
            true_delay=self.plant.D if c.history == "published" else None,
            tau_d=self._tau_d_for(dwell) if entry.uses_dwell_time else None,
            use_dwell_time=dwell, mode=c.mode,
            signal=(signal or self.signal()) if entry.needs_signal else None,
            averages=self.averages(K) if entry.needs_averages else None)
        return registry.build(entry.name, inputs)

    def _tau_d_for(self, dwell: bool) -> float:
        tau_d = self.signal_config.tau_d
        if tau_d is None:
            if dwell:
                raise ConfigurationError("signal.tau_d: required by a controller with "
                                         "use_dwell_time")
            return self.simulation.h
        return tau_d

    def start_values(self) -> dict[str, float | int]:
        """FMI start values of the plant FMU (``PlantSpec.start_values()``)."""
        return dict(self.plant_spec().start_values())


# ----------------------------------------------------------------------------- sources


def shipped_names() -> list[str]:
    """Names of the scenario files shipped in ``orchestrator/scenarios``."""
    folder = resources.files("orchestrator").joinpath("scenarios")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve_source(source) -> Path:
    """A path to an existing file, or the shipped scenario of that name."""
    path = Path(source)
    if path.is_file():
        return path.resolve()
    shipped = resources.files("orchestrator").joinpath("scenarios", f"{source}.toml")
    if not str(source).endswith(".toml") and shipped.is_file():
        return Path(str(shipped))
    names = ", ".join(shipped_names())
    raise ConfigurationError(f"scenario {str(source)!r}: no such file and no shipped scenario "
                             f"of that name (shipped: {names})")


def read_toml(path) -> dict[str, Any]:
    """Parse a TOML file, turning syntax errors into ConfigurationError naming the file."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"{path}: TOML syntax: {exc}") from None


def check(source, overrides=None) -> list[str]:
    """Return every problem of a scenario file as messages ([] when it is valid)."""
    try:
        Scenario.load(source, overrides)
    except ConfigurationError as exc:
        return list(exc.problems)
    return []


def _plain(obj):
    if isinstance(obj, Mapping):
        return {k: _plain(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj
