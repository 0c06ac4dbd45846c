"""The sections of a scenario file and their validation.

``[plant]``, ``[design]``, ``[controller]``, ``[signal]`` and ``[simulation]`` each become a
frozen dataclass (:class:`PlantConfig`, :class:`DesignConfig`, :class:`ControllerConfig`,
:class:`SignalConfig`, :class:`SimulationConfig`); :func:`build_sections` validates a parsed
file as a whole and returns them (:class:`Sections`), every problem recorded by its TOML path
(``plant.modes[2].B: 3 rows, expected 2``). :class:`orchestrator.scenario.Scenario` is built
from them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from orchestrator.scenario_schema import AVERAGES, INTEGRATORS, SCHEMA, check_keys, suggest
from orchestrator.signals import SwitchingSignal
from swdelay.constants import DISCRETIZATIONS, HISTORIES, NORMS
from swdelay.errors import ConfigurationError
from swdelay.modes import column_if_flat, parse_modes
from swdelay.validation import Problems

Matrix = tuple[tuple[float, ...], ...]


def _tup(arr) -> Any:
    """Nested tuples of floats from an array (hashable, immutable)."""
    a = np.asarray(arr, dtype=float)
    return float(a) if a.ndim == 0 else tuple(_tup(r) for r in a)


@dataclass(frozen=True)
class Mode:
    """One mode (A_i, B_i) of plant (1)."""

    A: Matrix
    B: Matrix


@dataclass(frozen=True)
class PlantConfig:
    """``[plant]``: the delay D, X(0), the input history on [-D, 0) and the modes."""

    D: float
    x0: tuple[float, ...]
    u_history: tuple[float, ...]
    modes: tuple[Mode, ...]
    max_state_norm: float = 1e10

    @property
    def A(self) -> np.ndarray:
        """Stacked A_i, shape (p, n, n)."""
        return np.array([m.A for m in self.modes], dtype=float)

    @property
    def B(self) -> np.ndarray:
        """Stacked B_i, shape (p, n, m)."""
        return np.array([m.B for m in self.modes], dtype=float)

    @property
    def dims(self) -> tuple[int, int, int]:
        """(n states, m inputs, p modes)."""
        return len(self.x0), len(self.u_history), len(self.modes)


@dataclass(frozen=True)
class LqrConfig:
    """``design.lqr``: LQR weights Q (n x n) and R (m x m)."""

    Q: Matrix
    R: Matrix


@dataclass(frozen=True)
class DesignConfig:
    """``[design]``: the gains K_i (poles, LQR or explicit), weights, averages (8)-(9)."""

    poles: tuple | None = None
    lqr: LqrConfig | None = None
    K: tuple | None = None
    Q: tuple | None = None
    average: str = "chebyshev"
    norm: int | str = 2
    A_bar: Matrix | None = None
    B_bar: Matrix | None = None
    K_bar: Matrix | None = None


@dataclass(frozen=True)
class ControllerConfig:
    """``[controller]``: which control law and how it is discretised."""

    type: str = "U1"
    mode: int | None = None
    use_dwell_time: bool = True
    discretization: str = "exact"
    history: str = "own"
    delay: float | None = None


@dataclass(frozen=True)
class SignalConfig:
    """``[signal]``: a CSV file, explicit instants and modes, or a random draw (seed)."""

    file: str | None = None
    instants: tuple[float, ...] | None = None
    modes: tuple[int, ...] | None = None
    random: int | None = None
    first_mode: int | None = None
    tau_d: float | None = None
    tau_bar_d: float | None = None
    snap: bool = False


@dataclass(frozen=True)
class SimulationConfig:
    """``[simulation]``: step h, horizon T, plant integrator, optional wall-clock limit (s)."""

    h: float
    T: float
    integrator: str = "exact"
    timeout: float | None = None

    @property
    def n_steps(self) -> int:
        """K = T / h."""
        return int(round(self.T / self.h))


class Sections(NamedTuple):
    """The validated sections of a scenario file, and its name and description."""

    plant: PlantConfig
    design: DesignConfig
    controller: ControllerConfig
    signal: SignalConfig
    simulation: SimulationConfig
    name: str
    description: str


def _section(raw: Mapping, name: str) -> dict:
    value = raw.get(name, {})
    return dict(value) if isinstance(value, Mapping) else {}


def build_sections(raw: Mapping[str, Any], problems: Problems, base_dir: Path | None
                   ) -> Sections | None:
    """Validate a parsed scenario section by section; None when a section is unusable.

    Every problem is added to ``problems`` (each by its TOML path), so that one error can
    list them all.
    """
    if not isinstance(raw, Mapping):
        problems.add(f"scenario: expected a table, got {type(raw).__name__}")
        return None
    n_before = len(problems.messages)
    check_keys(raw, SCHEMA, "", problems)
    bad_paths = {m.split(":", 1)[0] for m in problems.messages[n_before:]}
    clean = _drop_bad(raw, bad_paths)
    sim = _simulation(_section(clean, "simulation"), problems)
    plant, dims = _plant(_section(clean, "plant"), problems)
    design = _design(_section(clean, "design"), dims, problems)
    controller = _controller(_section(clean, "controller"), dims, problems)
    signal = _signal_config(_section(clean, "signal"), problems)
    if sim is not None and signal is not None and dims is not None:
        _signal_checks(signal, dims[2], sim, controller, problems, base_dir)
    if None in (sim, plant, design, controller, signal) or sim.integrator == "invalid":
        return None
    _delay_checks(plant, controller, signal, sim, problems)
    return Sections(plant, design, controller, signal, sim, str(clean.get("name", "")),
                    str(clean.get("description", "")))


def _drop_bad(raw: Mapping, bad: set[str], where: str = "") -> dict:
    out = {}
    for key, value in raw.items():
        path = f"{where}.{key}" if where else key
        if path in bad:
            continue
        if isinstance(value, Mapping):
            out[key] = _drop_bad(value, bad, path)
        elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
            out[key] = [_drop_bad(v, bad, f"{path}[{i + 1}]") for i, v in enumerate(value)]
        else:
            out[key] = value
    return out


def _choice(value, choices, path: str, problems: Problems):
    if value not in choices:
        listed = ", ".join(repr(c) for c in choices)
        problems.add(f"{path}: {value!r} is not one of {listed}"
                     f"{suggest(str(value), [str(c) for c in choices])}")
        return None
    return value


def _simulation(raw: dict, problems: Problems) -> SimulationConfig | None:
    for key in ("h", "T"):
        if key not in raw:
            problems.add(f"simulation.{key}: required")
    h = problems.positive(raw["h"], "simulation.h") if "h" in raw else None
    T = problems.positive(raw["T"], "simulation.T") if "T" in raw else None
    if h is not None and T is not None:
        problems.multiple_of(T, h, "simulation.T")
    integrator = _choice(raw.get("integrator", "exact"), INTEGRATORS, "simulation.integrator",
                         problems)
    timeout = raw.get("timeout")
    if timeout is not None:
        timeout = problems.positive(timeout, "simulation.timeout")
    if None in (h, T):
        return None
    # a bad integrator is already reported; the grid still lets the signal be checked
    return SimulationConfig(h, T, integrator or "invalid", timeout)


def _plant(raw: dict, problems: Problems):
    """Return (PlantConfig or None, (n, m, p) or None)."""
    D = problems.positive(raw["D"], "plant.D") if "D" in raw else None
    if "D" not in raw:
        problems.add("plant.D: required")
    modes_raw = raw.get("modes") or []
    if not modes_raw:
        problems.add("plant.modes: at least one [[plant.modes]] table with A and B is required")
        return None, None
    modes, nm = _modes(modes_raw, problems)
    if nm is None:
        return None, None
    n, m = nm
    dims = (n, m, len(modes_raw))
    x0 = _vector(raw.get("x0"), n, "plant.x0", problems, required=True)
    u_hist = _vector(raw.get("u_history", [0.0] * m), m, "plant.u_history", problems)
    norm = problems.positive(raw.get("max_state_norm", 1e10), "plant.max_state_norm")
    if None in (D, modes, x0, u_hist, norm):
        return None, dims
    return PlantConfig(D, x0, u_hist, modes, norm), dims


def _vector(value, size: int, path: str, problems: Problems, required=False):
    if value is None:
        if required:
            problems.add(f"{path}: required ({size} entries)")
        return None
    arr = problems.array(np.atleast_1d(np.asarray(value, dtype=object)).tolist(), path, 1,
                         (size,))
    return None if arr is None else _tup(arr)


def _modes(modes_raw: list, problems: Problems):
    """Return (modes or None, (n, m) or None), parsed by :func:`swdelay.modes.parse_modes`."""
    parsed, nm = parse_modes(modes_raw, problems)
    modes = None if parsed is None else tuple(Mode(_tup(A), _tup(B)) for A, B in parsed)
    return modes, nm


def _design(raw: dict, dims, problems: Problems) -> DesignConfig | None:
    sources = [k for k in ("poles", "lqr", "K") if k in raw]
    if len(sources) != 1:
        problems.add("design: give exactly one of design.poles, design.lqr, design.K"
                     + (f" (got {', '.join(sources)})" if sources else ""))
    average = _choice(raw.get("average", "chebyshev"), AVERAGES, "design.average", problems)
    norm = raw.get("norm", 2)
    norm_key = norm.lower() if isinstance(norm, str) else norm
    if norm_key not in NORMS:
        problems.add(f"design.norm: {norm!r} is not one of 1, 2, 'inf', 'fro'")
    if dims is None:
        return None
    n, m, p = dims
    fields = {"average": average, "norm": norm_key}
    fields["poles"] = _poles(raw.get("poles"), n, p, problems)
    fields["lqr"] = _lqr(raw.get("lqr"), n, m, problems)
    fields["K"] = _stack(raw.get("K"), (p, m, n), "design.K", problems)
    fields["Q"] = _stack(raw.get("Q"), (p, n, n), "design.Q", problems)
    if fields["Q"] is not None:
        for i, Q in enumerate(np.array(fields["Q"])):
            _spd(Q, f"design.Q[{i + 1}]", problems, definite=True)
    fields["A_bar"] = _matrix(raw.get("A_bar"), (n, n), "design.A_bar", problems)
    fields["B_bar"] = _matrix(raw.get("B_bar"), (n, m), "design.B_bar", problems,
                              flat_column=m == 1)
    fields["K_bar"] = _matrix(raw.get("K_bar"), (m, n), "design.K_bar", problems)
    if len(sources) != 1 or average is None or norm_key not in NORMS:
        return None
    return DesignConfig(**fields)


def _poles(value, n: int, p: int, problems: Problems):
    if value is None:
        return None
    rows = value if value and isinstance(value[0], list) else [value]
    if len(rows) not in (1, p) or any(len(r) != n for r in rows):
        problems.add(f"design.poles: expected {n} poles (shared) or {p} lists of {n}, "
                     f"got {value!r}", dimension=True)
        return None
    try:
        parsed = [[complex(v) if isinstance(v, str) else float(v) for v in r] for r in rows]
    except (TypeError, ValueError):
        problems.add(f"design.poles: expected numbers (complex as strings '-1+2j'), "
                     f"got {value!r}")
        return None
    if any((v.real if isinstance(v, complex) else v) >= 0 for r in parsed for v in r):
        problems.add(f"design.poles: {value!r} has a pole with real part >= 0")
    out = [[str(v) if isinstance(v, complex) else v for v in r] for r in parsed]
    return tuple(tuple(r) for r in out) if len(out) > 1 else tuple(out[0])


def _lqr(value, n: int, m: int, problems: Problems):
    if value is None:
        return None
    for key in ("Q", "R"):
        if key not in value:
            problems.add(f"design.lqr.{key}: required")
    Q = problems.array(value.get("Q"), "design.lqr.Q", 2, (n, n)) if "Q" in value else None
    R = problems.array(value.get("R"), "design.lqr.R", 2, (m, m)) if "R" in value else None
    if Q is not None:
        _spd(Q, "design.lqr.Q", problems, definite=False)
    if R is not None:
        _spd(R, "design.lqr.R", problems, definite=True)
    return None if Q is None or R is None else LqrConfig(_tup(Q), _tup(R))


def _spd(M: np.ndarray, path: str, problems: Problems, definite: bool) -> None:
    if not np.allclose(M, M.T, rtol=1e-10, atol=1e-12):
        problems.add(f"{path}: not symmetric")
        return
    low = float(np.linalg.eigvalsh(M).min())
    if (definite and low <= 0) or (not definite and low < -1e-12 * max(1.0, abs(M).max())):
        what = "positive definite" if definite else "positive semidefinite"
        problems.add(f"{path}: not {what} (smallest eigenvalue {low:.3g})")


def _stack(value, shape, path: str, problems: Problems):
    if value is None:
        return None
    p, r, c = shape
    if not isinstance(value, list) or len(value) != p:
        problems.add(f"{path}: expected one matrix per mode ({p}), got {value!r}",
                     dimension=True)
        return None
    mats = [problems.array(v, f"{path}[{i + 1}]", 2, (r, c)) for i, v in enumerate(value)]
    return None if any(M is None for M in mats) else _tup(np.stack(mats))


def _matrix(value, shape, path: str, problems: Problems, flat_column: bool = False):
    if value is None:
        return None
    if flat_column:
        value = column_if_flat(value, shape[0])
    M = problems.array(value, path, 2, shape)
    return None if M is None else _tup(M)


def _controller(raw: dict, dims, problems: Problems) -> ControllerConfig | None:
    from controllers import registry

    kind = raw.get("type", "U1")
    entry = None
    try:
        entry = registry.get(kind)
    except ConfigurationError as exc:
        for msg in exc.problems:
            problems.add(msg)
        kind = None
    disc = _choice(raw.get("discretization", "exact"), DISCRETIZATIONS,
                   "controller.discretization", problems)
    history = _choice(raw.get("history", "own"), HISTORIES, "controller.history", problems)
    if entry is not None and disc is not None and history is not None:
        for msg in entry.check(disc, history):
            problems.add(msg)
    mode = raw.get("mode")
    if entry is not None and entry.needs_mode and mode is None:
        problems.add(f"controller.mode: required for type {kind!r}")
    if mode is not None and dims is not None and not 1 <= mode <= dims[2]:
        problems.add(f"controller.mode: {mode} is out of range 1..{dims[2]}")
    delay = raw.get("delay")
    if delay is not None:
        delay = problems.positive(delay, "controller.delay")
    if None in (kind, disc, history):
        return None
    return ControllerConfig(kind, mode, bool(raw.get("use_dwell_time", True)), disc, history,
                            delay)


def _signal_config(raw: dict, problems: Problems) -> SignalConfig | None:
    explicit = "instants" in raw or "modes" in raw
    sources = [name for name, present in (("signal.file", "file" in raw),
                                          ("signal.instants/modes", explicit),
                                          ("signal.random", "random" in raw)) if present]
    if len(sources) != 1:
        problems.add("signal: give exactly one of signal.file, signal.instants + signal.modes, "
                     "signal.random (a seed)" + (f" (got {', '.join(sources)})"
                                                 if sources else ""))
    if explicit and ("instants" not in raw or "modes" not in raw):
        problems.add("signal: signal.instants and signal.modes go together")
    tau = {k: problems.positive(raw[k], f"signal.{k}") if k in raw else None
           for k in ("tau_d", "tau_bar_d")}
    if None not in tau.values() and tau["tau_d"] > tau["tau_bar_d"]:
        problems.add(f"signal.tau_d: {tau['tau_d']} > signal.tau_bar_d = {tau['tau_bar_d']}")
    if "random" in raw and None in tau.values():
        problems.add("signal.random: needs signal.tau_d and signal.tau_bar_d")
    if len(sources) != 1:
        return None
    instants = tuple(float(v) for v in raw["instants"]) if "instants" in raw else None
    modes = tuple(raw["modes"]) if "modes" in raw else None
    return SignalConfig(raw.get("file"), instants, modes, raw.get("random"),
                        raw.get("first_mode"), tau["tau_d"], tau["tau_bar_d"],
                        bool(raw.get("snap", False)))


def _delay_checks(plant, controller, signal, sim, problems: Problems) -> None:
    h = sim.h
    delay = plant.D if controller.delay is None else controller.delay
    from controllers import registry

    entry = registry.get(controller.type)
    if entry.needs_delay:
        where = "controller.delay" if controller.delay is not None else "plant.D"
        problems.multiple_of(delay, h, f"{where} (the controller's delay D_c)")
    if signal.tau_d is not None and entry.uses_dwell_time:
        problems.multiple_of(signal.tau_d, h, "signal.tau_d")
    if entry.uses_dwell_time and controller.use_dwell_time and signal.tau_d is None:
        problems.add(f"signal.tau_d: required by {controller.type} with "
                     "controller.use_dwell_time = true")


def _signal_checks(signal, n_modes: int, sim, controller, problems: Problems, base_dir) -> None:
    try:
        sig = make_signal(signal, n_modes, sim, None if base_dir is None else str(base_dir))
    except ConfigurationError as exc:
        for msg in exc.problems:
            problems.add(msg if msg.startswith("signal") else f"signal: {msg}")
        return
    for msg in sig.problems(signal.tau_d, signal.tau_bar_d, n_modes, sim.T):
        problems.add(f"signal: {msg}")
    if not signal.snap:
        bad = sig.off_grid(sim.h)
        if bad:
            problems.add(f"signal: switching instant(s) {', '.join(map(repr, bad[:5]))} not "
                         f"on the grid h = {sim.h!r} (set signal.snap = true to round them)")


def signal_from_file(file, base_dir=None) -> SwitchingSignal:
    """The switching signal of a ``signal.file`` CSV (relative to ``base_dir`` if given).

    Raises
    ------
    ConfigurationError
        ``signal.file: ...`` if the file does not exist or does not hold a signal.
    """
    path = Path(file)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if not path.is_file():
        raise ConfigurationError(f"signal.file: {str(path)!r} does not exist")
    try:
        return SwitchingSignal.from_csv(path)
    except ConfigurationError as exc:
        raise ConfigurationError([f"signal.file: {m}" for m in exc.problems]) from None


def make_signal(cfg: SignalConfig, n_modes: int, sim: SimulationConfig, base_dir
                ) -> SwitchingSignal:
    """The switching signal of a ``[signal]`` section (a file, explicit, or drawn at random
    with the seed ``signal.random``), snapped to the grid on request."""
    if cfg.random is not None:
        return SwitchingSignal.random(n_modes, cfg.tau_d, cfg.tau_bar_d, sim.T,
                                      np.random.default_rng(cfg.random), grid=sim.h,
                                      first_mode=cfg.first_mode)
    if cfg.file is not None:
        sig = signal_from_file(cfg.file, base_dir)
    else:
        try:
            sig = SwitchingSignal(cfg.instants, cfg.modes)
        except ConfigurationError as exc:
            raise ConfigurationError([f"signal.instants/modes: {m}"
                                      for m in exc.problems]) from None
    return sig.snap(sim.h) if cfg.snap else sig
