"""What the plant FMU says about itself: modelDescription.xml and documentation/.

Everything here is generated from :mod:`fmus.variables` (names, value references, limits)
and the :class:`~fmus.spec.PlantSpec` whose values are the start values.
"""

from __future__ import annotations

import os
import time
from xml.sax.saxutils import quoteattr

import numpy as np

from fmus.spec import PlantSpec
from fmus.variables import FMI2_TYPES, plant_variables
from swdelay.linalg import zoh

BUILDER_VERSION = "2"
#: The date BUILDER_VERSION was set. It is the modelDescription's generationDateAndTime
#: (not the time of the build), so that two builds of the same sources give the same
#: bytes; ``SOURCE_DATE_EPOCH`` (reproducible-builds.org) overrides it.
BUILDER_DATE = "2026-12-15T00:00:00Z"


def _version() -> str:
    try:
        from importlib.metadata import PackageNotFoundError, version
        return version("swdelay")
    except PackageNotFoundError:   # running from a source tree that is not installed
        return "0+unknown"


#: The modelDescription's version: the swdelay release that built the FMU.
VERSION = _version()
AUTHOR = "the swdelay authors"
LICENSE = "BSD-3-Clause"
COPYRIGHT = "Copyright (c) 2026 the swdelay authors"
LOG_CATEGORIES = (
    ("logEvents", "instantiation, initialization and buffer events"),
    ("logStatusWarning", "messages with status Warning"),
    ("logStatusDiscard", "messages with status Discard"),
    ("logStatusError", "messages with status Error (always delivered)"),
    ("logStatusFatal", "messages with status Fatal (always delivered)"),
    ("logAll", "every category"),
)
#: The DefaultExperiment: 0 .. 10 s with h = 1 ms, shortened for a plant whose free
#: response would trip the divergence guard (see :func:`default_stop_time`).
DEFAULT_STOP_TIME = 10.0
DEFAULT_STEP = 1e-3
GUARD_MARGIN = 0.5


def generation_date() -> str:
    """``SOURCE_DATE_EPOCH`` as an ISO 8601 UTC time if set, else :data:`BUILDER_DATE`."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch and epoch.isdigit():
        return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(int(epoch)))
    return BUILDER_DATE


def default_stop_time(spec: PlantSpec, grid: float = 0.01) -> float:
    """Stop time of the DefaultExperiment: 10 s, or less if the free response diverges.

    The default inputs are u = 0 and sigma = 1, so a tool that runs the FMU with its
    defaults sees X(t) = e^{A_1 t} x0 + (the response to u_history on [0, D)). For an
    open-loop unstable A_1 that can exceed ``max_state_norm`` before 10 s, and the FMU
    then stops with "diverged". The experiment ends at the last multiple of ``grid``
    before |X| reaches GUARD_MARGIN * max_state_norm (at least one grid step).
    """
    A, B = spec.A[0], spec.B[0]
    steps = round(DEFAULT_STOP_TIME / grid)
    Phi, Gamma = zoh(A, B, grid)
    x, limit = spec.x0.copy(), GUARD_MARGIN * spec.max_state_norm
    for k in range(steps):
        t0, t1 = k * grid, (k + 1) * grid
        if t1 <= spec.D:
            x = Phi @ x + Gamma @ spec.u_history
        elif t0 < spec.D:
            P1, G1 = zoh(A, B, spec.D - t0)
            P2, _ = zoh(A, B, t1 - spec.D)
            x = P2 @ (P1 @ x + G1 @ spec.u_history)
        else:
            x = Phi @ x
        if not np.all(np.isfinite(x)) or np.linalg.norm(x) > limit:
            return round(max(k, 1) * grid, 12)
    return DEFAULT_STOP_TIME


def variables(spec: PlantSpec) -> list[dict]:
    """Every FMI 2 scalar variable in modelDescription order, with its value reference.

    Built from :func:`fmus.variables.plant_variables`: the Real elements are numbered
    first, the Integer ones after them.
    """
    start = spec.start_values()
    out: list[dict] = []
    for var in plant_variables(spec.n_states, spec.n_inputs, spec.n_modes):
        attrs = {}
        if var.minimum is not None:
            attrs = {"min": var.minimum, "max": var.maximum}
        default = 0.0 if var.causality == "input" and var.type == "Float64" else None
        if var.name == "sigma":
            default = 1
        for name, vr, description in var.elements():
            out.append(dict(name=name, type=FMI2_TYPES[var.type], vr=vr,
                            causality=var.causality, variability=var.variability,
                            initial=var.initial if var.causality != "input" else None,
                            description=description, start=start.get(name, default),
                            attrs=attrs))
    return out


def format_value(value) -> str:
    return str(value) if isinstance(value, (int, np.integer)) else repr(float(value))


def scalar_variable_xml(v: dict) -> str:
    attrs = (f'name={quoteattr(v["name"])} valueReference="{v["vr"]}" '
             f'description={quoteattr(v["description"])} causality="{v["causality"]}" '
             f'variability="{v["variability"]}"')
    if v["initial"]:
        attrs += f' initial="{v["initial"]}"'
    inner = " ".join(f'{k}="{format_value(val)}"' for k, val in v["attrs"].items())
    if v["start"] is not None and v["initial"] != "calculated":
        inner = (inner + " " if inner else "") + f'start="{format_value(v["start"])}"'
    return f'    <ScalarVariable {attrs}>\n      <{v["type"]} {inner}/>\n    </ScalarVariable>'


def _structure_rows(tag: str, attr: str, indent: str, unknowns) -> list[str]:
    """ModelStructure elements ``<tag attr="k" dependencies="..."/>`` of (k, deps) pairs."""
    return [f'{indent}<{tag} {attr}="{k}" dependencies="{" ".join(map(str, deps))}"/>'
            for k, deps in unknowns]


def model_description_xml(fmi_version: int, *, identifier: str, token: str,
                          description: str, variables_xml, outputs, initial_unknowns,
                          stop_time: float, step_size: float | None = None,
                          variable_step: bool = True, fixed_step: float | None = None,
                          sources: tuple[str, ...] = ()) -> str:
    """The modelDescription.xml shared by the plant, controller and signal FMUs.

    Parameters
    ----------
    fmi_version : int
        2 (FMI 2.0, ``guid``) or 3 (FMI 3.0, ``instantiationToken``).
    identifier : str
        The model name and the CoSimulation modelIdentifier.
    token : str
        The GUID (FMI 2) or instantiation token (FMI 3).
    description : str
        The model's description attribute (quoted here).
    variables_xml : iterable of str
        The ModelVariables lines, already indented.
    outputs, initial_unknowns : iterable of (int, sequence of int)
        The ModelStructure: (index or value reference, dependencies) of each unknown;
        FMI 2 indices, FMI 3 value references.
    stop_time : float
        The DefaultExperiment's stopTime.
    step_size : float, optional
        The DefaultExperiment's stepSize; omitted if None.
    variable_step : bool
        canHandleVariableCommunicationStepSize.
    fixed_step : float, optional
        FMI 3 only: the fixedInternalStepSize attribute, omitted if None.
    sources : tuple of str
        FMI 2 only: the CoSimulation SourceFiles.

    Returns
    -------
    str
        The XML document.
    """
    nl = "\n"
    variable = "true" if variable_step else "false"
    if fmi_version == 2:
        files = nl.join(f'        <File name="{name}"/>' for name in sources)
        head = (f'  fmiVersion="2.0"\n  modelName="{identifier}"\n  guid="{token}"')
        tail = '\n  variableNamingConvention="structured"\n  numberOfEventIndicators="0">'
        cosim = f"""  <CoSimulation
    modelIdentifier="{identifier}"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="{variable}"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="false">
    <SourceFiles>
{files}
    </SourceFiles>
  </CoSimulation>"""
        structure = nl.join([
            "    <Outputs>", *_structure_rows("Unknown", "index", "      ", outputs),
            "    </Outputs>", "    <InitialUnknowns>",
            *_structure_rows("Unknown", "index", "      ", initial_unknowns),
            "    </InitialUnknowns>"])
    else:
        head = (f'  fmiVersion="3.0"\n  modelName="{identifier}"\n'
                f'  instantiationToken="{token}"')
        tail = '\n  variableNamingConvention="structured">'
        fixed = ("" if fixed_step is None
                 else f'\n    fixedInternalStepSize="{format_value(fixed_step)}"')
        cosim = f"""  <CoSimulation
    modelIdentifier="{identifier}"
    needsExecutionTool="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canGetAndSetFMUState="true"
    canSerializeFMUState="true"
    providesDirectionalDerivatives="false"
    providesAdjointDerivatives="false"
    providesPerElementDependencies="false"
    canHandleVariableCommunicationStepSize="{variable}"{fixed}
    maxOutputDerivativeOrder="0"
    providesIntermediateUpdate="false"
    canReturnEarlyAfterIntermediateUpdate="false"
    hasEventMode="false"/>"""
        structure = nl.join(
            _structure_rows("Output", "valueReference", "    ", outputs)
            + _structure_rows("InitialUnknown", "valueReference", "    ", initial_unknowns))
    cats = nl.join(f'    <Category name="{n}" description={quoteattr(d)}/>'
                   for n, d in LOG_CATEGORIES)
    step = "" if step_size is None else f' stepSize="{format_value(step_size)}"'
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
{head}
  description={quoteattr(description)}
  author={quoteattr(AUTHOR)}
  version="{VERSION}"
  copyright={quoteattr(COPYRIGHT)}
  license="{LICENSE}"
  generationTool="swdelay fmus/build.py {BUILDER_VERSION}"
  generationDateAndTime="{generation_date()}"{tail}
{cosim}
  <LogCategories>
{cats}
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="{format_value(stop_time)}"{step}/>
  <ModelVariables>
{nl.join(variables_xml)}
  </ModelVariables>
  <ModelStructure>
{structure}
  </ModelStructure>
</fmiModelDescription>
"""


def _plant_text(spec: PlantSpec) -> str:
    """The plant's description attribute, with its sizes."""
    return (f"Switched linear plant dX/dt = A_sigma X + B_sigma u(t - D) with n = "
            f"{spec.n_states} states, m = {spec.n_inputs} inputs, p = {spec.n_modes} modes")


def model_description(spec: PlantSpec, guid: str, model_identifier: str,
                      sources: tuple[str, ...]) -> str:
    """Return the FMI 2.0 modelDescription.xml for the given spec, GUID and identifier."""
    vs = variables(spec)
    index = {v["name"]: i for i, v in enumerate(vs, start=1)}
    outputs = [v for v in vs if v["causality"] == "output"]

    def initial_dep(v):
        name, k = v["name"].rstrip("]").split("[")
        return index[f"x0[{k}]" if name == "x" else f"u_history[{k}]"]

    return model_description_xml(
        2, identifier=model_identifier, token=guid, description=_plant_text(spec),
        variables_xml=[scalar_variable_xml(v) for v in vs],
        outputs=[(index[v["name"]], ()) for v in outputs],
        initial_unknowns=[(index[v["name"]], (initial_dep(v),)) for v in outputs],
        stop_time=default_stop_time(spec), step_size=DEFAULT_STEP, sources=sources)


def _fmi3_start(var, start: dict) -> str | None:
    """The FMI 3 start attribute of a variable: its elements' start values, row-major."""
    if var.causality == "output":
        return None
    if var.causality == "input":
        return "1" if var.name == "sigma" else " ".join(["0.0"] * var.size)
    return " ".join(format_value(start[name]) for name, _, _ in var.elements())


def _fmi3_variable_xml(var, start: dict) -> str:
    desc = var.description.format(i="i", r="r", c="c") if var.dims else var.description
    attrs = (f'name="{var.name}" valueReference="{var.vr3}" description={quoteattr(desc)} '
             f'causality="{var.causality}" variability="{var.variability}"')
    if var.initial and var.causality != "input":
        attrs += f' initial="{var.initial}"'
    if var.minimum is not None:
        attrs += f' min="{var.minimum}" max="{var.maximum}"'
    value = _fmi3_start(var, start)
    if value is not None:
        attrs += f' start="{value}"'
    if not var.dims:
        return f"    <{var.type} {attrs}/>"
    dims = "".join(f'<Dimension start="{d}"/>' for d in var.dims)
    return f"    <{var.type} {attrs}>{dims}</{var.type}>"


#: The FMI 3 independent variable, value reference 0, first of every FMI 3 FMU's variables.
TIME_VARIABLE_FMI3 = ('    <Float64 name="time" valueReference="0" causality="independent" '
                      'variability="continuous" description="simulation time"/>')


def model_description_fmi3(spec: PlantSpec, token: str, model_identifier: str) -> str:
    """Return the FMI 3.0 modelDescription.xml: the same variables as arrays.

    ``A`` is a p x n x n Float64 array with dimensions, ``x``, ``u``, ``u_delayed`` are
    vectors, ``sigma`` is Int32, and ``time`` (value reference 0) is the independent
    variable; the value references come from :func:`fmus.variables.plant_variables`.
    """
    table = plant_variables(spec.n_states, spec.n_inputs, spec.n_modes)
    by = {v.name: v for v in table}
    start = spec.start_values()
    outputs = [v for v in table if v.causality == "output"]
    return model_description_xml(
        3, identifier=model_identifier, token=token, description=_plant_text(spec),
        variables_xml=[TIME_VARIABLE_FMI3, *(_fmi3_variable_xml(v, start) for v in table)],
        outputs=[(v.vr3, ()) for v in outputs],
        initial_unknowns=[(v.vr3, (by["x0" if v.name == "x" else "u_history"].vr3,))
                          for v in outputs],
        stop_time=default_stop_time(spec), step_size=DEFAULT_STEP)


def build_description_fmi3(model_identifier: str, sources: tuple[str, ...]) -> str:
    """``sources/buildDescription.xml`` of the FMI 3 FMU."""
    files = "\n".join(f'      <SourceFile name="{name}"/>' for name in sources)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{model_identifier}">
    <SourceFileSet language="C99">
{files}
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
"""


def build_txt(model_identifier: str, fmi_version: int = 2) -> str:
    """``documentation/build.txt``: how to compile ``sources/`` by hand."""
    return f"""Build the binary from these sources (C99, any FMI {fmi_version} importer platform):

    gcc -std=c99 -O2 -fPIC -shared -fvisibility=hidden -I. *.c -o {model_identifier}.so -lm

config.h fixes the GUID, the dimensions, the start values and the variable table of this
FMU; the official FMI {fmi_version}.0 headers are included. To link several FMUs into one
program, compile each one's sources with
-DFMI{fmi_version}_FUNCTION_PREFIX={model_identifier}_ (every internal symbol takes the
prefix too). See readme.md for the equations and the timing contract.
"""


def index_html(readme: str, model_identifier: str) -> str:
    """``documentation/index.html``: the readme rendered by markdown-it-py."""
    from markdown_it import MarkdownIt

    body = MarkdownIt("commonmark").enable("table").render(readme)
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            f"<title>{model_identifier}</title>\n</head>\n<body>\n{body}</body>\n</html>\n")
