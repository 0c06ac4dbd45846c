"""The plant specification: mode matrices, delay, initial state and input history.

A :class:`PlantSpec` holds the values that become the start values of the plant FMU's
parameters (they are compiled into the FMU, so a freshly instantiated FMU already carries
them; an importer may still override any of them before ``fmi2ExitInitializationMode``).
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swdelay.constants import INTEGRATORS, MAX_BUFFER_LIMIT
from swdelay.errors import ConfigurationError
from swdelay.modes import parse_modes
from swdelay.validation import Problems, check_modes

PLANT_KEYS = {"D", "x0", "u_history", "integrator", "max_state_norm", "max_buffer_samples",
              "modes"}


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class PlantSpec:
    """Switched linear plant (1) with a constant input delay, dX/dt = A_sigma X + B_sigma u(t - D).

    Parameters
    ----------
    A : array_like, shape (p, n, n)
        State matrices A_1 .. A_p (mode i is ``A[i - 1]``).
    B : array_like, shape (p, n, m)
        Input matrices B_1 .. B_p.
    D : float
        Input delay, > 0. A step commanded at t_k acts on the plant from t_k + D.
    x0 : array_like, shape (n,), optional
        Initial state X(t0); zeros by default.
    u_history : array_like, shape (m,), optional
        Constant input acting on the plant on [t0, t0 + D) (the input "before t0"); zeros by
        default.
    integrator : {"exact", "euler"}
        ``"exact"`` integrates each piece of constant input with the exponential of
        [[A, B], [0, 0]]; ``"euler"`` takes one explicit Euler step per piece, which with
        D = N h is X_{k+1} = X_k + h (A_{sigma_k} X_k + B_{sigma_k} u_{k-N}).
    max_state_norm : float
        Divergence guard: a step that leaves |x|_2 above this value (or not finite) fails
        with a message containing "diverged".
    max_buffer_samples : int
        Cap on the delay-buffer length (about D / h_min + 2 samples are needed).

    Raises
    ------
    DimensionError
        If the matrices or vectors do not fit together (message names the matrix).
    ConfigurationError
        For non-finite values, D <= 0, an unknown integrator, etc. (all problems at once).
    """

    A: np.ndarray
    B: np.ndarray
    D: float
    x0: np.ndarray | None = None
    u_history: np.ndarray | None = None
    integrator: str = "exact"
    max_state_norm: float = 1e10
    max_buffer_samples: int = 1_000_000
    _digest: str = field(default="", init=False, repr=False, compare=False)

    def __post_init__(self):
        A, B = check_modes(self.A, self.B, name="plant.modes")
        n, m = A.shape[1], B.shape[2]
        problems = Problems()
        D = problems.positive(self.D, "D")
        x0 = np.zeros(n) if self.x0 is None else problems.array(self.x0, "x0", 1, (n,))
        uh = (np.zeros(m) if self.u_history is None
              else problems.array(self.u_history, "u_history", 1, (m,)))
        if self.integrator not in INTEGRATORS:
            problems.add(f"integrator: {self.integrator!r} is not one of "
                         f"{sorted(INTEGRATORS)}")
        bound = problems.positive(self.max_state_norm, "max_state_norm")
        cap = self.max_buffer_samples
        if isinstance(cap, bool) or not isinstance(cap, (int, np.integer)) \
                or not 2 <= cap <= MAX_BUFFER_LIMIT:
            problems.add(f"max_buffer_samples: {cap!r} is not an integer in "
                         f"[2, {MAX_BUFFER_LIMIT}]")
        if x0 is not None and bound is not None:
            # math.hypot scales its arguments: |x0| of huge entries is named, not inf
            flat = [float(v) for v in np.asarray(x0, dtype=float).ravel()]
            x0_norm = math.hypot(*flat)
            if x0_norm > bound:
                problems.add(f"x0: |x0| = {x0_norm:g} exceeds max_state_norm = {bound:g}")
            elif not math.isfinite(sum(v * v for v in flat)):
                # the FMU's check and divergence guard take sqrt(sum x_i^2) in doubles
                problems.add(f"x0: |x0| = {x0_norm:g}: the sum of its squares overflows a "
                             f"double, which the plant's divergence guard computes (|x0| "
                             f"must stay below {math.sqrt(sys.float_info.max):.3g})")
        problems.raise_if_any()
        for name, value in (("A", _frozen(A)), ("B", _frozen(B)), ("D", D), ("x0", _frozen(x0)),
                            ("u_history", _frozen(uh)), ("max_state_norm", bound),
                            ("max_buffer_samples", int(cap))):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_digest", hashlib.sha256(
            json.dumps(self._canonical(), sort_keys=True).encode()).hexdigest())

    # ------------------------------------------------------------------ dimensions
    @property
    def n_states(self) -> int:
        """n, the number of states."""
        return self.A.shape[1]

    @property
    def n_inputs(self) -> int:
        """m, the number of inputs."""
        return self.B.shape[2]

    @property
    def n_modes(self) -> int:
        """p, the number of modes."""
        return self.A.shape[0]

    # ------------------------------------------------------------------ identity
    def _canonical(self) -> dict:
        return {"A": [float(v).hex() for v in self.A.ravel()], "shape": list(self.B.shape),
                "B": [float(v).hex() for v in self.B.ravel()], "D": float(self.D).hex(),
                "x0": [float(v).hex() for v in self.x0],
                "u_history": [float(v).hex() for v in self.u_history],
                "integrator": self.integrator,
                "max_state_norm": float(self.max_state_norm).hex(),
                "max_buffer_samples": self.max_buffer_samples}

    @property
    def digest(self) -> str:
        """SHA-256 of the exact values (bit patterns of every float), used as a cache key."""
        return self._digest

    def __eq__(self, other) -> bool:
        return isinstance(other, PlantSpec) and other.digest == self.digest

    def __hash__(self) -> int:
        return hash(self.digest)

    # ------------------------------------------------------------------ FMI values
    def start_values(self) -> dict[str, float | int]:
        """Return the FMI start values of every parameter, keyed by structured name.

        Returns
        -------
        dict
            ``{"D": ..., "max_state_norm": ..., "integrator": 1 | 2,
            "max_buffer_samples": ..., "x0[r]": ..., "u_history[c]": ...,
            "A[i,r,c]": ..., "B[i,r,c]": ...}`` with 1-based indices.
        """
        values: dict[str, float | int] = {
            "D": float(self.D), "max_state_norm": float(self.max_state_norm),
            "integrator": INTEGRATORS[self.integrator],
            "max_buffer_samples": int(self.max_buffer_samples)}
        values.update({f"x0[{r + 1}]": float(v) for r, v in enumerate(self.x0)})
        values.update({f"u_history[{c + 1}]": float(v) for c, v in enumerate(self.u_history)})
        for name, M in (("A", self.A), ("B", self.B)):
            for (i, r, c), v in np.ndenumerate(M):
                values[f"{name}[{i + 1},{r + 1},{c + 1}]"] = float(v)
        return values

    # ------------------------------------------------------------------ constructors
    @classmethod
    def default(cls, n_states: int, n_inputs: int, n_modes: int) -> PlantSpec:
        """The spec used when none is given: p copies of a delayed integrator chain.

        A_i = 0 and B_i = [I_m; 0] truncated to n rows (input c drives state c), D = 1,
        x0 = 0, u_history = 0, exact integrator, so x(t) = int_0^t u(s - D) ds.
        """
        problems = Problems()
        for name, value in (("n_states", n_states), ("n_inputs", n_inputs),
                            ("n_modes", n_modes)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                problems.add(f"{name}: {value!r} is not an integer >= 1", dimension=True)
        problems.raise_if_any()
        A = np.zeros((n_modes, n_states, n_states))
        B = np.zeros((n_modes, n_states, n_inputs))
        for c in range(min(n_states, n_inputs)):
            B[:, c, c] = 1.0
        return cls(A=A, B=B, D=1.0)

    @classmethod
    def from_toml(cls, path: str | Path) -> PlantSpec:
        """Read the ``[plant]`` table of a scenario TOML file.

        Keys: ``D``, optional ``x0``, ``u_history``, ``integrator``, ``max_state_norm``,
        ``max_buffer_samples``, and one ``[[plant.modes]]`` table per mode with ``A`` (list
        of rows) and ``B`` (list of rows). ``[simulation] integrator`` is used when
        ``[plant]`` has none; other tables of the file are ignored.

        Raises
        ------
        ConfigurationError
            If the file cannot be read or parsed, has no ``[plant]`` table, or holds
            unknown keys or invalid values.
        """
        try:
            import tomllib
        except ModuleNotFoundError:  # Python 3.10
            import tomli as tomllib
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigurationError(f"{path}: cannot read: {exc.strerror}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ConfigurationError(f"{path}: invalid TOML: {exc}") from exc
        plant = data.get("plant")
        simulation = data.get("simulation")
        if isinstance(plant, dict) and "integrator" not in plant and isinstance(simulation, dict) \
                and "integrator" in simulation:
            plant = {**plant, "integrator": simulation["integrator"]}
        return cls.from_mapping(plant, source=str(path))

    @classmethod
    def from_mapping(cls, plant, source: str = "scenario") -> PlantSpec:
        """Build a spec from a ``[plant]`` mapping as parsed from TOML (see :meth:`from_toml`)."""
        if not isinstance(plant, dict):
            raise ConfigurationError(f"{source}: missing [plant] table")
        unknown = sorted(set(plant) - PLANT_KEYS)
        problems = Problems()
        if unknown:
            problems.add(f"{source}: unknown key(s) in [plant]: {', '.join(unknown)}; "
                         f"allowed: {', '.join(sorted(PLANT_KEYS))}")
        modes = plant.get("modes")
        parsed = None
        if not isinstance(modes, list) or not modes:
            problems.add(f"{source}: [plant] needs at least one [[plant.modes]] table with A and B")
        else:
            for i, mode in enumerate(modes, start=1):
                if isinstance(mode, dict) and set(mode) - {"A", "B"}:
                    problems.add(f"{source}: plant.modes[{i}] must have exactly the keys A and B")
            parsed, _ = parse_modes(modes, problems, where=f"{source}: plant.modes")
        if "D" not in plant:
            problems.add(f"{source}: [plant] needs D (the input delay)")
        problems.raise_if_any()
        kwargs = {k: plant[k] for k in ("x0", "u_history", "integrator", "max_state_norm",
                                        "max_buffer_samples") if k in plant}
        return cls(A=[A for A, _ in parsed], B=[B for _, B in parsed], D=plant["D"], **kwargs)
