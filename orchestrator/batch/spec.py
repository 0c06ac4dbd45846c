"""Run specs, their canonical serialisation and content-addressed run ids.

A :class:`RunSpec` is a scenario (a shipped name or a TOML path), a set of overrides
(``key -> value``, the ``--set`` keys of the scenario) and, for a Monte Carlo sample, a
root ``seed`` and a ``sample`` index. Its run id is the sha256 of the canonical JSON
(sorted keys, exact float repr, see :func:`canonical_json`) of :meth:`RunSpec.payload`:
the digest of the scenario's *content* (never its path), the overrides, seed and sample,
the plant FMU's identity and the code's identity (see :mod:`orchestrator.batch.identity`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from swdelay.constants import ENGINES
from swdelay.errors import ConfigurationError

#: Version of the canonical payload; bump it when the payload layout changes.
SPEC_FORMAT = 2

#: Override keys that select the controller: pairs of runs differing only in these keys
#: ran on the same plant and signal (the paired comparisons of :mod:`orchestrator.analysis`).
CONTROLLER_KEYS = ("controller.type", "controller.use_dwell_time")


def known_controllers() -> tuple[str, ...]:
    """The controller type names a scenario accepts (the one place batches ask)."""
    from controllers.registry import names

    return names()


def check_controllers(names: Sequence[str], flag: str = "--controllers") -> list[str]:
    """Return ``names`` if every one is a known controller type, else raise.

    Raises
    ------
    ConfigurationError
        Naming every unknown name, the flag, and the known names.
    """
    names = list(names)
    known = known_controllers()
    unknown = [n for n in names if n not in known]
    if not names:
        raise ConfigurationError(f"{flag}: give at least one controller "
                                 f"({', '.join(known)})")
    if unknown:
        raise ConfigurationError(f"{flag}: unknown controller(s) {', '.join(map(repr, unknown))}"
                                 f"; known: {', '.join(known)}")
    return names


def _canonical_value(value: Any) -> Any:
    if isinstance(value, (bool, str)) or value is None:
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            raise ConfigurationError(f"value {value!r} is not finite; a run spec needs "
                                     "finite numbers")
        return value
    if isinstance(value, dict):
        return {str(k): _canonical_value(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_canonical_value(v) for v in value]
    raise ConfigurationError(f"value {value!r} of type {type(value).__name__} cannot be "
                             "part of a run spec")


def _plain_json(obj: Any) -> bool:
    """True when json.dumps alone serialises ``obj`` canonically (only builtin types)."""
    kind = type(obj)
    if kind in (str, int, float, bool) or obj is None:
        return kind is not float or math.isfinite(obj)
    if kind is dict:
        return all(type(k) is str and _plain_json(v) for k, v in obj.items())
    if kind in (list, tuple):
        return all(_plain_json(v) for v in obj)
    return False


def canonical_json(obj: Any) -> str:
    """Serialise ``obj`` canonically: sorted keys, no whitespace, exact float repr.

    Integers and floats stay distinct (``1`` is not ``1.0``), NumPy scalars become Python
    numbers, tuples become lists; NaN and infinity are refused.

    Examples
    --------
    >>> canonical_json({"b": 0.1, "a": [1, 2.0]})
    '{"a":[1,2.0],"b":0.1}'
    """
    value = obj if _plain_json(obj) else _canonical_value(obj)
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)


def digest_of(obj: Any) -> str:
    """sha256 hex digest of :func:`canonical_json` of ``obj``."""
    return hashlib.sha256(canonical_json(obj).encode("ascii")).hexdigest()


def run_id_of(payload: dict) -> str:
    """The run id of a payload (:meth:`RunSpec.payload`): :func:`digest_of` it."""
    return digest_of(payload)


@dataclass(frozen=True)
class RunSpec:
    """One run: a scenario, overrides and (for a Monte Carlo sample) a seed and index.

    Parameters
    ----------
    scenario : str
        A shipped scenario name (``"paper"``) or the path of a TOML file. Only the driver
        reads it; workers receive its content.
    overrides : tuple of (str, value), or dict
        ``--set`` style overrides, e.g. ``(("plant.D", 1.05), ("controller.type", "U2"))``;
        stored sorted by key.
    seed : int, optional
        Root seed of the batch.
    sample : int, optional
        Monte Carlo sample index k: the run's switching signal is drawn at random (with the
        scenario's dwell bounds) from ``numpy.random.SeedSequence(seed).spawn(N)[k]``,
        which is the same for every N > k. Without it the scenario's own signal is used.
    engine : {"python", "compiled"}
        The loop of :meth:`orchestrator.cosim.CoSimulation.run`. Part of the run id when it
        is not the default ``"python"`` (so the ids of Python-loop runs are unchanged).
    """

    scenario: str
    overrides: tuple = ()
    seed: int | None = None
    sample: int | None = None
    engine: str = "python"

    def __post_init__(self) -> None:
        if self.sample is not None and self.seed is None:
            raise ConfigurationError("sample: a Monte Carlo sample needs a seed")
        if self.engine not in ENGINES:
            raise ConfigurationError(f"engine: {self.engine!r} is not one of "
                                     f"{', '.join(ENGINES)}")
        object.__setattr__(self, "overrides", _sorted_overrides(self.overrides))

    @property
    def override_dict(self) -> dict:
        """The overrides as a dict."""
        return dict(self.overrides)

    def with_overrides(self, **changes) -> RunSpec:
        """A copy with some overrides added or replaced (keys with dots via ``**{}``)."""
        merged = self.override_dict | changes
        return replace(self, overrides=tuple(merged.items()))

    def payload(self, *, scenario_sha256: str, fmu: str, code: dict) -> dict:
        """The dict whose canonical JSON defines the run id (see :func:`run_id_of`).

        Parameters
        ----------
        scenario_sha256 : str
            Digest of the scenario's content (the TOML as parsed, with a signal file
            inlined), not of its path: moving a file keeps the ids, editing it changes them.
        fmu : str
            Identity of the plant FMU (a digest of its sources, flags and dimensions).
        code : dict
            ``{"version": ..., "sha256": ...}``: the package version and the digest of its
            Python and C sources.
        """
        payload = {"format": SPEC_FORMAT, "scenario_sha256": scenario_sha256,
                   "overrides": self.override_dict, "seed": self.seed, "sample": self.sample,
                   "fmu": fmu, "code": code}
        if self.engine != "python":
            payload["engine"] = self.engine
        return payload

    def run_id(self, *, scenario_sha256: str, fmu: str, code: dict) -> str:
        """``run_id_of(self.payload(...))``, with the overrides serialised once per set.

        The text hashed is exactly :func:`canonical_json` of :meth:`payload` (keys in
        sorted order: code, fmu, format, overrides, sample, scenario_sha256, seed); a test
        compares both ways.
        """
        sample = "null" if self.sample is None else int(self.sample)
        seed = "null" if self.seed is None else int(self.seed)
        head = _id_head(code.get("sha256"), code.get("version"), len(code), self.engine, fmu,
                        self.overrides)
        h = head.copy()
        h.update(f'{sample},"scenario_sha256":{_json_str(scenario_sha256)},"seed":{seed}}}'
                 .encode("ascii"))
        return h.hexdigest()

    def pair_key(self, scenario_sha256: str) -> str:
        """Digest shared by the runs that differ only in :data:`CONTROLLER_KEYS`."""
        sample = "null" if self.sample is None else int(self.sample)
        seed = "null" if self.seed is None else int(self.seed)
        engine = "" if self.engine == "python" else f'"engine":{_json_str(self.engine)},'
        text = (f'{{{engine}"overrides":{_pair_overrides_json(self.overrides)},'
                f'"sample":{sample},"scenario_sha256":{_json_str(scenario_sha256)},'
                f'"seed":{seed}}}')
        return hashlib.sha256(text.encode("ascii")).hexdigest()[:16]

    def _sample(self, k: int) -> RunSpec:
        """This validated spec with sample ``k``: a copy made without re-validating (the
        Monte Carlo builder makes 100,000 of them)."""
        copy = object.__new__(RunSpec)
        copy.__dict__.update(self.__dict__, sample=k)
        return copy

    def signal_seed(self) -> np.random.SeedSequence | None:
        """``SeedSequence(seed).spawn(N)[sample]`` for any N > sample (None without one)."""
        if self.sample is None:
            return None
        return np.random.SeedSequence(self.seed, spawn_key=(int(self.sample),))

    def describe(self) -> str:
        """Short text naming the spec in error messages."""
        over = " ".join(f"{k}={v}" for k, v in self.overrides)
        extra = f" seed={self.seed} sample={self.sample}" if self.sample is not None else ""
        if self.engine != "python":
            extra += f" engine={self.engine}"
        return f"{self.scenario}{' ' + over if over else ''}{extra}"


@functools.lru_cache(maxsize=256)
def _json_str(text: str) -> str:
    return f'"{text}"' if text.isascii() and text.isalnum() else json.dumps(text)


def _normalize(overrides) -> tuple:
    items = overrides.items() if isinstance(overrides, dict) else overrides
    pairs = tuple(sorted((str(k), v) for k, v in items))
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        raise ConfigurationError(f"overrides: duplicate keys in {keys!r}")
    return pairs


_SORTED: dict = {}


def _sorted_overrides(overrides) -> tuple:
    """Overrides as a key-sorted tuple of pairs, memoised per (hashable) input tuple."""
    if not isinstance(overrides, tuple):
        return _normalize(overrides)
    try:
        return _SORTED[overrides]
    except KeyError:
        pairs = _normalize(overrides)
        if len(_SORTED) > 10_000:
            _SORTED.clear()
        _SORTED[overrides] = pairs
        return pairs
    except TypeError:              # an unhashable value (an array override)
        return _normalize(overrides)


_PAIR_JSON: dict = {}


def _pair_overrides_json(pairs: tuple) -> str:
    """:func:`_overrides_json` of the overrides without :data:`CONTROLLER_KEYS`."""
    try:
        return _PAIR_JSON[pairs]
    except KeyError:
        text = _overrides_json(tuple((k, v) for k, v in pairs if k not in CONTROLLER_KEYS))
        if len(_PAIR_JSON) > 10_000:
            _PAIR_JSON.clear()
        _PAIR_JSON[pairs] = text
        return text
    except TypeError:
        return _overrides_json(tuple((k, v) for k, v in pairs if k not in CONTROLLER_KEYS))


_HEADS: dict = {}


def _id_head(code_sha, version, size: int, engine: str, fmu: str, overrides: tuple):
    """sha256 state after the run-id text up to ``"sample":`` (the part shared by every
    sample of one variant), memoised."""
    key = (code_sha, version, size, engine, fmu, overrides)
    try:
        return _HEADS[key]
    except KeyError:
        pass
    except TypeError:              # an unhashable value (an array override)
        key = None
    engine_json = "" if engine == "python" else f'"engine":{_json_str(engine)},'
    text = (f'{{"code":{_code_json(code_sha, version, size)},{engine_json}'
            f'"fmu":{_json_str(fmu)},"format":{SPEC_FORMAT},'
            f'"overrides":{_overrides_json(overrides)},"sample":')
    head = hashlib.sha256(text.encode("ascii"))
    if key is not None:
        if len(_HEADS) > 10_000:
            _HEADS.clear()
        _HEADS[key] = head
    return head


@functools.lru_cache(maxsize=8)
def _code_json(sha256, version, size: int) -> str:
    code = {"sha256": sha256, "version": version}
    if size != 2:
        raise ConfigurationError(f"code identity: expected keys sha256, version; got {size}")
    return canonical_json(code)


_OVERRIDES_JSON: dict = {}


def _overrides_json(pairs: tuple) -> str:
    """canonical_json of a sorted override tuple as a dict, memoised per tuple."""
    try:
        return _OVERRIDES_JSON[pairs]
    except KeyError:
        text = canonical_json(dict(pairs))
        if len(_OVERRIDES_JSON) > 10_000:
            _OVERRIDES_JSON.clear()
        _OVERRIDES_JSON[pairs] = text
        return text
    except TypeError:              # an unhashable value (an array override)
        return canonical_json(dict(pairs))


def montecarlo_specs(scenario: str, n: int, *, controllers: Sequence[str] = ("U1", "U2",
                     "exact"), seed: int = 0, no_dwell_too: bool = False,
                     overrides: dict | None = None, engine: str = "python") -> list[RunSpec]:
    """Specs of an ``n``-sample Monte Carlo over random dwell-admissible signals.

    Every controller of sample k runs on the same signal (same ``seed`` and ``sample``).
    With ``no_dwell_too`` the controllers that use dwell knowledge (registry flag
    ``uses_dwell_time``: U1, U2) also run without it (``controller.use_dwell_time = False``).

    Returns
    -------
    list of RunSpec
        Ordered by sample, then controller.

    Raises
    ------
    ConfigurationError
        For ``n < 1`` or an unknown controller name.
    """
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or n < 1:
        raise ConfigurationError(f"n: {n!r} is not an integer >= 1")
    from controllers.registry import uses_dwell_time

    controllers = check_controllers(controllers)
    base = dict(overrides or {})
    dwell_switch = {ctrl: uses_dwell_time(ctrl) for ctrl in controllers}
    variants = []
    for ctrl in controllers:
        dwell = (True, False) if no_dwell_too and dwell_switch[ctrl] else (True,)
        for use in dwell:
            extra = {"controller.type": ctrl}
            if dwell_switch[ctrl]:
                extra["controller.use_dwell_time"] = use
            variants.append(tuple((base | extra).items()))
    variants = [RunSpec(scenario, over, seed, 0, engine) for over in variants]  # validated
    return [v._sample(k) for k in range(n) for v in variants]


def sweep_specs(scenario: str, grid: dict[str, Sequence], *,
                overrides: dict | None = None, engine: str = "python") -> list[RunSpec]:
    """Specs of the Cartesian product of ``grid`` (key -> values), last key fastest."""
    keys = list(grid)
    base = dict(overrides or {})
    combos = [dict()]
    for key in keys:
        if not len(grid[key]):
            raise ConfigurationError(f"--grid {key}: no values")
        if key == "controller.type":
            check_controllers(grid[key], "--grid controller.type")
        combos = [c | {key: v} for c in combos for v in grid[key]]
    return [RunSpec(scenario, tuple((base | c).items()), engine=engine) for c in combos]


def parse_grid_values(text: str, typer: Callable[[str], Any] | None = None) -> list:
    """Values of one ``--grid`` entry.

    ``"a:b:n"`` is n evenly spaced floats from a to b inclusive (rounded to 12 significant
    digits, so ``0.9:1.1:21`` gives 0.94, not 0.9400000000000001); ``"v1,v2,..."`` is a
    list, each value typed by ``typer`` (default :func:`parse_literal`).
    """
    typer = typer or parse_literal
    parts = text.split(":")
    if len(parts) == 3 and "," not in text:
        try:
            lo, hi, num = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise ConfigurationError(f"--grid range {text!r}: expected start:stop:count") \
                from None
        if num < 1:
            raise ConfigurationError(f"--grid range {text!r}: count must be >= 1")
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ConfigurationError(f"--grid range {text!r}: start and stop must be finite")
        return [float(f"{v:.12g}") for v in np.linspace(lo, hi, num)]
    return [typer(v.strip()) for v in text.split(",") if v.strip()]


def parse_literal(text: str) -> Any:
    """``"true"``/``"false"`` -> bool, then int, then float, else the string itself."""
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text
