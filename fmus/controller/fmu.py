"""Build the controller FMU (FMI 2.0 Co-Simulation): sources, model description, zip, cache.

One FMU per law and size: the law, n, m, p and (for the exact predictor) the length of
the switching-signal table are fixed in the binary; every value (matrices, gains,
averages, h, D_c, tau_d, ...) is a parameter whose start value is the design the FMU was
built from (a controller's ``describe()`` dictionary, e.g. ``Scenario.controller()``).
The C sources are the generic FMI glue (``fmus/common``), the controller core
(``fmus/controller/*.c``) and the model on top of it (``model.c``, ``model_state.c``);
``config.h`` is generated here from :mod:`fmus.controller.fmu_variables`.  The bytes are
reproducible and cached by content like the plant's (:mod:`fmus.build`).
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from fmus import build as plant_build
from fmus import packaging
from fmus.controller.fmu_variables import (
    DISCRETIZATION_CODES,
    HISTORY_CODES,
    KINDS,
    controller_variables,
    storage_offsets,
)
from fmus.description import (
    BUILDER_VERSION,
    TIME_VARIABLE_FMI3,
    VERSION,
    _fmi3_variable_xml,
    generation_date,
    model_description_xml,
    scalar_variable_xml,
)
from fmus.variables import FMI2_TYPES, c_table
from swdelay.errors import ConfigurationError, DimensionError

CONTROLLER_DIR = Path(__file__).resolve().parent
COMMON_DIR = plant_build.COMMON_DIR
_MODEL_SOURCES = ("instance.c", "fmu_state.c", "runtime.c", "linalg.c", "predictor.c",
                  "step.c", "params.c", "tables.c", "sums.c", "conv.c", "pocketfft.c",
                  "state.c", "model.c", "model_state.c")


def c_sources(fmi_version: int = 2) -> tuple[str, ...]:
    """The C sources of the FMI 2 or FMI 3 controller FMU, in its flat ``sources/``."""
    return (*plant_build.glue_sources(fmi_version), *_MODEL_SOURCES)


#: The C sources of the FMI 2 controller FMU (what C harnesses link).
C_SOURCES = c_sources(2)
_OWN = ("predictor.c", "step.c", "params.c", "tables.c", "sums.c", "conv.c", "pocketfft.c",
        "state.c", "model.c", "model_state.c", "predictor.h", "core.h", "tables.h", "conv.h",
        "pocketfft.h", "LICENSE-pocketfft", "ctrl_fmu.h", "readme.md")
FMU_BUILDER_VERSION = "1"
#: The DefaultExperiment lasts this many samples, so that a tool that divides it into 500
#: communication steps (the FMI Compliance Checker's default) steps the controller with h.
DEFAULT_SAMPLES = 500


@functools.cache
def source_files(fmi_version: int = 2) -> dict[str, bytes]:
    """The C sources, headers and readme shipped in ``sources/``, by name (read once)."""
    files = {name: data for name, data in plant_build.source_files(fmi_version).items()
             if name not in ("model.c", "state.c", "plant.h", "readme.md")}
    files.update({name: (CONTROLLER_DIR / name).read_bytes() for name in _OWN})
    return files


def model_identifier(kind: str, n: int, m: int, p: int, signal_length: int = 0) -> str:
    """``swdelay_controller_u1_n2_m1_p3`` (the exact predictor adds ``_l<entries>``)."""
    law = kind.lower().replace("-", "_")
    tail = f"_l{signal_length}" if kind == "exact" else ""
    return f"swdelay_controller_{law}_n{n}_m{m}_p{p}{tail}"


# ---------------------------------------------------------------------- start values
def start_values(description: Mapping, u_history=None) -> dict[str, object]:
    """FMI 2 start value of every parameter element, from a ``describe()`` dictionary.

    Parameters
    ----------
    description : mapping
        ``controller.describe()`` of a :mod:`controllers` law (or of
        :class:`fmus.controller.CompiledController`).
    u_history : array_like, shape (m,), optional
        The input acting before t0 (the plant's ``u_history``); default 0.

    Returns
    -------
    dict
        ``{"A[1,1,1]": 0.5, ..., "discretization": 1, ...}``: what
        :class:`orchestrator.fmu_controller.FMUController` and the SSP export set.
    """
    d = dict(description)
    kind = d.get("name")
    if kind not in KINDS:
        raise ConfigurationError(f"controller: {kind!r} is not one of {', '.join(KINDS)}")
    A = np.asarray(d["A"], dtype=float)
    B = np.asarray(d["B"], dtype=float)
    if A.ndim != 3 or B.ndim != 3 or B.shape[:2] != A.shape[:2]:
        raise DimensionError(f"A, B: shapes {A.shape} and {B.shape}; expected (p, n, n), "
                             "(p, n, m)")
    p, n, m = B.shape
    values: dict[str, object] = {"A": A, "B": B, "h": float(d["h"])}
    for name in ("K", "A_bar", "B_bar", "K_bar"):
        if d.get(name) is not None:
            values[name] = np.asarray(d[name], dtype=float)
    if kind != "state-feedback":
        values["delay"] = float(d["delay"])
        values["true_delay"] = float(d.get("true_delay") or 0.0)
        uh = np.zeros(m) if u_history is None else np.asarray(u_history, dtype=float)
        values["u_history"] = np.broadcast_to(uh.reshape(-1), (m,)).copy()
        values["discretization"] = DISCRETIZATION_CODES[d.get("discretization", "exact")]
        values["history"] = HISTORY_CODES[d.get("history", "own")]
    if kind in ("U1", "U2"):
        values["tau_d"] = float(d.get("tau_d") or 0.0)
        values["use_dwell_time"] = int(bool(d.get("use_dwell_time", True)))
    if kind == "single-mode":
        values["mode"] = int(d["mode"])
    if kind == "exact":
        values["signal_instants"] = np.asarray(d["signal"]["instants"], dtype=float)
        values["signal_modes"] = np.asarray(d["signal"]["modes"], dtype=np.int64)
    table = controller_variables(kind, n, m, p, _signal_length(d))
    out: dict[str, object] = {}
    for var in table:
        if var.causality != "parameter":
            continue
        if var.name not in values:
            raise ConfigurationError(f"{var.name}: required by {kind}")
        flat = np.asarray(values[var.name]).reshape(-1)
        if flat.size != var.size:
            raise DimensionError(f"{var.name}: {flat.size} values; expected {var.size}")
        for (name, _, _), value in zip(var.elements(), flat):
            out[name] = int(value) if var.type == "Int32" else float(value)
    return out


def _signal_length(d: Mapping) -> int:
    return len(d["signal"]["instants"]) if d.get("name") == "exact" else 0


def _dims(d: Mapping) -> tuple[str, int, int, int, int]:
    B = np.asarray(d["B"])
    p, n, m = B.shape
    return d["name"], n, m, p, _signal_length(d)


def _input_start(var) -> list:
    return [1 if var.name == "sigma" else 0.0] * var.size


# ---------------------------------------------------------------------- config.h
def _c_list(values, integer: bool) -> str:
    vals = [str(int(v)) for v in values] if integer else [repr(float(v)) for v in values]
    return "{" + ", ".join(vals or ["0"]) + "}"


def config_header(description: Mapping, start: Mapping[str, object], guid: str) -> str:
    """``config.h``: GUID, law, sizes, storage offsets, start values and variable table."""
    kind, n, m, p, L = _dims(description)
    table = controller_variables(kind, n, m, p, L)
    floats: list[float] = []
    ints: list[int] = []
    for var in table:
        store = ints if var.type == "Int32" else floats
        if var.causality == "parameter":
            store.extend(start[name] for name, _, _ in var.elements())
        elif var.causality == "input":
            store.extend(_input_start(var))
        else:
            store.extend([0.0] * var.size)
    return "\n".join([
        "/* Generated by fmus/controller/fmu.py: the controller FMU's law, sizes, storage and "
        "variables. */",
        "#ifndef SWDELAY_CONFIG_H",
        "#define SWDELAY_CONFIG_H",
        f'#define MODEL_GUID "{guid}"',
        f"#define CTRL_FMU_KIND {KINDS[kind]}",
        f"#define CTRL_FMU_N {n}",
        f"#define CTRL_FMU_M {m}",
        f"#define CTRL_FMU_P {p}",
        f"#define CTRL_FMU_L {L}",
        f"#define CTRL_FMU_N_FLOAT {max(len(floats), 1)}",
        f"#define CTRL_FMU_N_INT {max(len(ints), 1)}",
        f"#define CTRL_FMU_OFFSETS {_c_list(storage_offsets(table), True)}",
        f"#define CTRL_FMU_START_FLOAT {_c_list(floats, False)}",
        f"#define CTRL_FMU_START_INT {_c_list(ints, True)}",
        c_table(table, prefix="CTRL"),
        "#endif", ""])


# ---------------------------------------------------------------------- modelDescription
def model_description(description: Mapping, start: Mapping[str, object], guid: str,
                      ident: str) -> str:
    """The FMI 2.0 modelDescription.xml of the controller FMU."""
    kind, n, m, p, L = _dims(description)
    table = controller_variables(kind, n, m, p, L)
    rows, index = [], {}
    for var in table:
        attrs = {"min": var.minimum, "max": var.maximum} if var.minimum is not None else {}
        defaults = _input_start(var)
        for k, (name, vr, text) in enumerate(var.elements()):
            index[name] = len(rows) + 1
            value = start.get(name, defaults[k] if var.causality == "input" else None)
            rows.append(dict(name=name, type=FMI2_TYPES[var.type], vr=vr,
                             causality=var.causality, variability=var.variability,
                             initial=var.initial if var.causality != "input" else None,
                             description=text, start=value, attrs=attrs))
    by = {v.name: v for v in table}
    inputs = [index[name] for v in ("x", "sigma") for name, _, _ in by[v].elements()]
    history = [index[name] for name, _, _ in by["u_history"].elements()] \
        if "u_history" in by else []
    outs, init = [], []
    for var in (by["u"], by["tau"], by["P"]):
        deps = [index["sigma"]] if var.name == "tau" else inputs
        at_init = history if var.name == "u" else []
        for name, _, _ in var.elements():
            outs.append((index[name], deps))
            init.append((index[name], at_init))
    return model_description_xml(
        2, identifier=ident, token=guid, description=_text(kind, n, m, p),
        variables_xml=[scalar_variable_xml(v) for v in rows], outputs=outs,
        initial_unknowns=init, stop_time=DEFAULT_SAMPLES * start["h"],
        step_size=start["h"], variable_step=False, sources=C_SOURCES)


def _text(kind: str, n: int, m: int, p: int) -> str:
    """The controller's description attribute, with its law and sizes."""
    return (f"swdelay {kind} controller (u = +K x) sampled every h, with n = {n} states, "
            f"m = {m} inputs, p = {p} modes")


def model_description_fmi3(description: Mapping, start: Mapping[str, object], token: str,
                           ident: str) -> str:
    """The FMI 3.0 modelDescription.xml: the same variables as arrays (value refs vr3)."""
    kind, n, m, p, L = _dims(description)
    table = controller_variables(kind, n, m, p, L)
    by = {v.name: v for v in table}
    inputs = (by["x"].vr3, by["sigma"].vr3)
    history = (by["u_history"].vr3,) if "u_history" in by else ()
    names = ("u", "tau", "P")
    return model_description_xml(
        3, identifier=ident, token=token, description=_text(kind, n, m, p),
        variables_xml=[TIME_VARIABLE_FMI3, *(_fmi3_variable_xml(v, start) for v in table)],
        outputs=[(by[name].vr3, (by["sigma"].vr3,) if name == "tau" else inputs)
                 for name in names],
        initial_unknowns=[(by[name].vr3, history if name == "u" else ()) for name in names],
        stop_time=DEFAULT_SAMPLES * start["h"], step_size=start["h"], variable_step=False,
        fixed_step=start["h"])


# ---------------------------------------------------------------------- build and cache
def content_hash(description: Mapping, start: Mapping[str, object],
                 fmi_version: int = 2) -> str:
    """SHA-256 over the sources, the builders, the law and sizes and the start values."""
    h = hashlib.sha256(f"swdelay-controller/{FMU_BUILDER_VERSION}/{BUILDER_VERSION}/"
                       f"{VERSION}/{generation_date()}/{' '.join(packaging.CFLAGS)}/"
                       f"fmi{fmi_version}/".encode())
    builders = {name: (path / name).read_bytes() for path, name in (
        (CONTROLLER_DIR, "fmu.py"), (CONTROLLER_DIR, "fmu_variables.py"),
        (plant_build.FMUS_DIR, "variables.py"), (plant_build.FMUS_DIR, "description.py"),
        (plant_build.FMUS_DIR, "build.py"), (plant_build.FMUS_DIR, "packaging.py"))}
    for name, data in sorted({**source_files(fmi_version), **builders}.items()):
        h.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    h.update(repr(_dims(description)).encode())
    h.update(repr(sorted(start.items())).encode())
    return h.hexdigest()


def _build(description: Mapping, start: Mapping[str, object], target: Path,
           fmi_version: int) -> None:
    guid = packaging.guid_from(content_hash(description, start, fmi_version))
    ident = model_identifier(*_dims(description))
    xml = (model_description(description, start, guid, ident) if fmi_version == 2
           else model_description_fmi3(description, start, guid, ident))
    packaging.package_fmu(
        target, ident=ident, fmi_version=fmi_version, files=source_files(fmi_version),
        config_h=config_header(description, start, guid), sources=c_sources(fmi_version),
        readme=(CONTROLLER_DIR / "readme.md").read_text(encoding="utf-8"),
        model_description=xml, what="the controller FMU")


def controller_fmu(description: Mapping, u_history=None, fmi_version: int = 2) -> Path:
    """The cached controller FMU of a design (``describe()``), built on first use.

    Parameters
    ----------
    description : mapping
        ``controller.describe()``; its values are the FMU's start values.
    u_history : array_like, shape (m,), optional
        Start value of the parameter ``u_history`` (default 0).
    fmi_version : {2, 3}
        FMI 2.0 (scalar variables) or FMI 3.0 (arrays) Co-Simulation, same model.c.

    Raises
    ------
    ConfigurationError
        If the design lacks a parameter of its law or the cache is not writable.
    DimensionError
        If a parameter has the wrong number of values.
    FMUError
        If no C compiler is found or compilation fails.
    """
    packaging.check_fmi_version(fmi_version)
    start = start_values(description, u_history)
    ident = model_identifier(*_dims(description))
    digest = content_hash(description, start, fmi_version)[:20]
    path = packaging.writable_cache() / f"{ident}-fmi{fmi_version}-{digest}.fmu"
    return packaging.cached_build(
        path, lambda target: _build(description, start, target, fmi_version))


def build_controller_fmu(description: Mapping, out: str | Path, *, u_history=None,
                         force: bool = False, fmi_version: int = 2) -> Path:
    """Write the controller FMU of a design to ``out`` (a file, or a directory).

    Refuses (ConfigurationError) to replace an existing file that is not an FMU written
    by swdelay unless ``force``.  See :func:`controller_fmu` for the rest.
    """
    out = Path(out)
    if out.is_dir():
        out = out / f"{model_identifier(*_dims(description))}.fmu"
    packaging.refuse_foreign(out, force)
    return packaging.copy_out(controller_fmu(description, u_history, fmi_version), out)
