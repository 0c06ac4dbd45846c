"""Scenario files: one frozen dataclass tree, loaded from TOML and validated as a whole.

A scenario fixes the plant (1), the design of the gains and average matrices (8)-(9), the
controller, the switching signal and the time grid. Every problem in a file is reported at
once, each by its TOML path (``plant.modes[2].B: 3 rows, expected 2``; ``[[plant.modes]]``
tables are numbered from 1, like the modes). ``--set key=value`` overrides are typed by the
same schema. See ``orchestrator/scenarios/paper.toml`` for a complete example.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from orchestrator.signals import SwitchingSignal
from swdelay.constants import DISCRETIZATIONS, HISTORIES, NORMS
from swdelay.constants import INTEGRATORS as _INTEGRATOR_CODES
from swdelay.errors import ConfigurationError
from swdelay.modes import column_if_flat, parse_modes
from swdelay.validation import Problems

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

AVERAGES = ("chebyshev", "mean")
INTEGRATORS = tuple(_INTEGRATOR_CODES)

#: The schema: a kind per key, a dict for a sub-table, a 1-tuple for an array of tables.
SCHEMA: dict[str, Any] = {
    "name": "str",
    "description": "str",
    "plant": {"D": "number", "x0": "array", "u_history": "array", "max_state_norm": "number",
              "modes": ({"A": "array", "B": "array"},)},
    "design": {"poles": "array", "lqr": {"Q": "array", "R": "array"}, "K": "array",
               "Q": "array", "average": "str", "norm": "norm", "A_bar": "array",
               "B_bar": "array", "K_bar": "array"},
    "controller": {"type": "str", "mode": "int", "use_dwell_time": "bool",
                   "discretization": "str", "history": "str", "delay": "number"},
    "signal": {"file": "str", "instants": "array", "modes": "array", "random": "int",
               "first_mode": "int", "tau_d": "number", "tau_bar_d": "number", "snap": "bool"},
    "simulation": {"h": "number", "T": "number", "integrator": "str", "timeout": "number"},
}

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
        scenario = _build(raw, problems, None if base_dir is None else Path(base_dir))
        problems.raise_if_any()
        return scenario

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
        return _make_signal(self.signal_config, self.n_modes, self.simulation, self.base_dir)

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


# ----------------------------------------------------------------------------- overrides

_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def _schema_at(key: str) -> tuple[list[tuple[str, int | None]], Any]:
    """Split ``plant.modes[2].A`` into parts and return the schema kind at that key."""
    node: Any = SCHEMA
    parts: list[tuple[str, int | None]] = []
    done = ""
    for piece in key.split("."):
        match = _PART.match(piece)
        if not match or not isinstance(node, dict):
            raise ConfigurationError(f"--set {key}: cannot parse the key at {piece!r}")
        name, index = match.group(1), match.group(2)
        if name not in node:
            raise ConfigurationError(f"--set {key}: unknown key "
                                     f"{(done + '.' if done else '') + name!r}"
                                     f"{_suggest(name, node, done)}")
        node = node[name]
        if isinstance(node, tuple):
            if index is None:
                raise ConfigurationError(f"--set {key}: {name} is an array of tables; "
                                         f"write {name}[i].KEY (i from 1)")
            node = node[0]
        elif index is not None:
            raise ConfigurationError(f"--set {key}: {name} is not an array of tables")
        parts.append((name, None if index is None else int(index)))
        done = f"{done}.{piece}" if done else piece
    if isinstance(node, dict):
        raise ConfigurationError(f"--set {key}: is a table; set one of its keys "
                                 f"({', '.join(node)})")
    return parts, node


def parse_override(item: str) -> tuple[str, Any]:
    """Split ``key=value`` and type the value by the schema (TOML syntax, bare strings ok).

    Examples
    --------
    >>> parse_override("controller.use_dwell_time=false")
    ('controller.use_dwell_time', False)
    >>> parse_override("simulation.integrator=euler")
    ('simulation.integrator', 'euler')
    """
    if "=" not in item:
        raise ConfigurationError(f"--set {item!r}: expected key=value")
    key, text = (s.strip() for s in item.split("=", 1))
    _, kind = _schema_at(key)
    return key, _typed(key, text, kind)


def _typed(key: str, text: str, kind: str) -> Any:
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = _NOT_TOML
    if kind == "str":
        return value if isinstance(value, str) else text
    if kind == "norm":
        return text if value is _NOT_TOML else value
    if kind == "bool":
        lowered = text.lower()
        if lowered in ("true", "false"):
            return lowered == "true"
        raise ConfigurationError(f"--set {key}: expected true or false, got {text!r}")
    if kind == "int" and isinstance(value, int) and not isinstance(value, bool):
        return value
    if kind == "number" and isinstance(value, (int, float)) and not isinstance(value, bool):
        return value
    if kind == "array" and isinstance(value, (list, int, float)) and not isinstance(value, bool):
        return value
    want = {"int": "an integer", "number": "a number", "array": "an array like [1, 2]"}[kind]
    raise ConfigurationError(f"--set {key}: expected {want}, got {text!r}")


_NOT_TOML = object()


def apply_overrides(raw: Mapping[str, Any], overrides: Iterable[str] | Mapping[str, Any]
                    ) -> dict[str, Any]:
    """Return a deep copy of ``raw`` with each override applied.

    ``overrides`` is an iterable of ``"key=value"`` strings (typed by :data:`SCHEMA`) or a
    mapping from dotted keys to values. Unknown keys and wrongly typed values raise
    ConfigurationError (all of them, together).
    """
    out = _deepcopy(raw)
    items = overrides.items() if isinstance(overrides, Mapping) else overrides
    problems = Problems()
    for item in items:
        try:
            key, value = parse_override(item) if isinstance(item, str) else item
            parts, _ = _schema_at(key)
            _assign(out, parts, value, key)
        except ConfigurationError as exc:
            for msg in exc.problems:
                problems.add(msg)
    problems.raise_if_any()
    return out


def _assign(raw: dict, parts, value, key: str) -> None:
    node = raw
    for i, (name, index) in enumerate(parts):
        last = i == len(parts) - 1
        if index is None:
            if last:
                node[name] = value
                return
            node = node.setdefault(name, {})
            continue
        tables = node.setdefault(name, [])
        if not 1 <= index <= len(tables) + 1:
            raise ConfigurationError(f"--set {key}: {name} has {len(tables)} tables; "
                                     f"index {index} is out of range (1-based)")
        if index == len(tables) + 1:
            tables.append({})
        node = tables[index - 1]


def _deepcopy(obj):
    if isinstance(obj, Mapping):
        return {k: _deepcopy(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_deepcopy(v) for v in obj]
    return obj


def _plain(obj):
    if isinstance(obj, Mapping):
        return {k: _plain(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def _suggest(name: str, allowed: Iterable[str], where: str = "") -> str:
    close = difflib.get_close_matches(name, list(allowed), n=1, cutoff=0.6)
    if not close:
        return ""
    return f" (did you mean {(where + '.' if where else '') + close[0]!r}?)"


# ----------------------------------------------------------------------------- validation


def _check_keys(raw: Mapping, schema: dict, where: str, problems: Problems) -> None:
    """Record unknown keys and values of the wrong TOML type, recursively."""
    for key, value in raw.items():
        path = f"{where}.{key}" if where else key
        if key not in schema:
            problems.add(f"{path}: unknown key{_suggest(key, schema, where)}")
            continue
        kind = schema[key]
        if isinstance(kind, dict):
            if not isinstance(value, Mapping):
                problems.add(f"{path}: expected a table, got {value!r}")
            else:
                _check_keys(value, kind, path, problems)
        elif isinstance(kind, tuple):
            if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
                problems.add(f"{path}: expected an array of tables ([[{path}]])")
                continue
            for i, table in enumerate(value):
                _check_keys(table, kind[0], f"{path}[{i + 1}]", problems)
        else:
            _check_kind(value, kind, path, problems)


def _check_kind(value, kind: str, path: str, problems: Problems) -> None:
    numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
    ok = {"str": isinstance(value, str), "bool": isinstance(value, bool),
          "int": isinstance(value, int) and not isinstance(value, bool),
          "number": numeric, "array": isinstance(value, list) or numeric,
          "norm": numeric or isinstance(value, str)}[kind]
    if not ok:
        want = {"str": "a string", "bool": "true or false", "int": "an integer",
                "number": "a number", "array": "an array", "norm": "1, 2, 'inf' or 'fro'"}
        problems.add(f"{path}: expected {want[kind]}, got {value!r}")


def _section(raw: Mapping, name: str) -> dict:
    value = raw.get(name, {})
    return dict(value) if isinstance(value, Mapping) else {}


def _build(raw: Mapping[str, Any], problems: Problems, base_dir: Path | None) -> Scenario | None:
    if not isinstance(raw, Mapping):
        problems.add(f"scenario: expected a table, got {type(raw).__name__}")
        return None
    n_before = len(problems.messages)
    _check_keys(raw, SCHEMA, "", problems)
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
    return Scenario(plant, design, controller, signal, sim, str(clean.get("name", "")),
                    str(clean.get("description", "")),
                    None if base_dir is None else str(base_dir))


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
                     f"{_suggest(str(value), [str(c) for c in choices])}")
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
        sig = _make_signal(signal, n_modes, sim, None if base_dir is None else str(base_dir))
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


def _make_signal(cfg: SignalConfig, n_modes: int, sim: SimulationConfig, base_dir
                 ) -> SwitchingSignal:
    if cfg.random is not None:
        return SwitchingSignal.random(n_modes, cfg.tau_d, cfg.tau_bar_d, sim.T,
                                      np.random.default_rng(cfg.random), grid=sim.h,
                                      first_mode=cfg.first_mode)
    if cfg.file is not None:
        path = Path(cfg.file)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        if not path.is_file():
            raise ConfigurationError(f"signal.file: {str(path)!r} does not exist")
        try:
            sig = SwitchingSignal.from_csv(path)
        except ConfigurationError as exc:
            raise ConfigurationError([f"signal.file: {m}" for m in exc.problems]) from None
    else:
        try:
            sig = SwitchingSignal(cfg.instants, cfg.modes)
        except ConfigurationError as exc:
            raise ConfigurationError([f"signal.instants/modes: {m}"
                                      for m in exc.problems]) from None
    return sig.snap(sim.h) if cfg.snap else sig
