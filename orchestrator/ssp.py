"""The closed loop as an SSP 1.0 package that other engines run: :func:`export_ssp`.

``loop.ssp`` holds ``SystemStructure.ssd`` (written with pyssp-standard) with three
components, ``plant`` (the plant FMU), ``controller`` (the controller FMU) and ``signal``
(the switching-signal source), the connections plant.x -> controller.x,
controller.u -> plant.u, signal.sigma -> plant.sigma and controller.sigma, every
parameter value inline (``ssd:ParameterValues``), the DefaultExperiment (start, stop)
with the step size in an OSP annotation (``osp:FixedStepAlgorithm baseStepSize``), and the
FMUs under ``resources/``.

The Jacobi rule
---------------
A fixed-step Jacobi master (libcosim) steps every FMU over [t_k, t_{k+1}] with the inputs
it transferred after the previous step.  x and sigma reach the controller without delay
(after the step to t_k they are x(t_k) and sigma(t_k)), but the controller's u_k, computed
in its step [t_k, t_{k+1}], reaches the plant one step later, at t_{k+1}.  The export
compensates exactly: the plant's delay parameter is D - h, so u_k acts from
t_{k+1} + D - h = t_k + D, the timing contract's instant (docs/architecture.md).  The
controller's output at initialization is u_history, which covers the extra step
[t0 + D - h, t0 + D), for a master that reads it before setting any input after
initialization (libcosim).  This needs D > h.  A master that propagates its links at t0
(fmu-manipulation-toolbox's container in parallel mode) reads u_0 there instead, so the
plant gets u_0 one step early: it must run sequentially with D.  A Gauss-Seidel master
that passes values in dependency order (u depends directly on x and sigma) must use D
itself; see docs/fmi-toolchains.md.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import uuid
import zipfile
from pathlib import Path

from swdelay.errors import ConfigurationError

#: Component names in the SSD.
PLANT, CONTROLLER, SIGNAL = "plant", "controller", "signal"
OSP_ANNOTATION = "com.opensimulationplatform"


def jacobi_plant_values(spec, h: float) -> dict[str, object]:
    """The plant's parameter values for a Jacobi master: D replaced by D - h (see above).

    Raises
    ------
    ConfigurationError
        If D <= h (no step of latency can be taken off the delay).
    """
    values = spec.start_values()
    D = float(values["D"])
    if not D > h * (1 + 1e-9):
        raise ConfigurationError(f"plant.D = {D!r} must exceed the step h = {h!r} to "
                                 "compensate the Jacobi master's one step of latency")
    values["D"] = D - h
    return values


def _parameters(values: dict[str, object]):
    """Inline ``ssd:ParameterValues`` (an ssv:ParameterSet) of one component."""
    from pyssp_standard.parameter_types import ParameterType
    from pyssp_standard.ssd import ParameterBinding
    from pyssp_standard.ssv import SSVElem

    ssv = SSVElem(name="values")
    for name, value in values.items():
        kind = "Integer" if isinstance(value, int) and not isinstance(value, bool) else "Real"
        typed = ParameterType(kind, {"value": str(int(value)) if kind == "Integer"
                                     else repr(float(value))})
        # pyssp-standard 0.9.1 writes unit=None as an attribute (lxml refuses None)
        typed.parameter = {k: v for k, v in typed.parameter.items() if v is not None}
        ssv.parameters.append({"name": name, "type_name": kind, "type_value": typed})
    return ParameterBinding(ssv=ssv)


def _component(name: str, fmu: Path, values: dict[str, object]):
    from fmpy import read_model_description
    from pyssp_standard.common_content_ssc import TypeInteger, TypeReal
    from pyssp_standard.ssd import Component, Connector

    md = read_model_description(str(fmu))
    comp = Component()
    comp.name = name
    comp.component_type = "application/x-fmu-sharedlibrary"
    comp.source = f"resources/{name}.fmu"
    for v in md.modelVariables:
        if v.causality in ("input", "output"):
            type_ = TypeInteger() if v.type == "Integer" else TypeReal(None)
            comp.connectors.append(Connector(name=v.name, kind=v.causality, type_=type_))
    comp.parameter_bindings = [_parameters(values)] if values else None
    return comp


def export_ssp(scenario, out, *, controller: str | None = None,
               use_dwell_time: bool | None = None, force: bool = False) -> Path:
    """Write the scenario's closed loop as ``out`` (an ``.ssp``) for a Jacobi master.

    Parameters
    ----------
    scenario : orchestrator.scenario.Scenario
    out : path
        The ``.ssp`` to write (through a temporary file, renamed into place).
    controller : str, optional
        The law ("U1", "U2", "exact", "state-feedback", "single-mode"); default the
        scenario's.
    use_dwell_time : bool, optional
        Overrides the scenario's ``controller.use_dwell_time``.
    force : bool
        Replace an existing ``out``.

    Returns
    -------
    pathlib.Path
        ``out``.

    Raises
    ------
    ConfigurationError
        If ``out`` exists (without ``force``), the plant's D does not exceed h, or a
        parameter is missing.
    FMUError
        If an FMU cannot be built.
    """
    from pyssp_standard.ssd import SSD, Connection, DefaultExperiment, System

    from fmus import plant_fmu
    from fmus.controller.fmu import controller_fmu, start_values
    from fmus.signal import signal_fmu

    out = Path(out)
    if out.exists() and not force:
        raise ConfigurationError(f"{out}: exists; refusing to overwrite it (use --force)")
    if out.exists() and out.is_dir():
        raise ConfigurationError(f"{out}: is a directory; expected an .ssp file path")
    h, T = float(scenario.simulation.h), float(scenario.simulation.T)
    spec = scenario.plant_spec()
    law = scenario.controller(controller, use_dwell_time=use_dwell_time)
    description = law.describe()
    signal = scenario.signal()
    plant_values = jacobi_plant_values(spec, h)
    ctrl_values = start_values(description, spec.u_history)
    fmus = {PLANT: (plant_fmu(spec), plant_values),
            CONTROLLER: (controller_fmu(description, spec.u_history), ctrl_values),
            SIGNAL: (signal_fmu(signal.instants, signal.modes, spec.n_modes), {})}
    n, m = spec.n_states, spec.n_inputs
    with tempfile.TemporaryDirectory(prefix="swdelay-ssp-") as tmp:
        root = Path(tmp) / "loop"
        (root / "resources").mkdir(parents=True)
        for name, (path, _) in fmus.items():
            shutil.copyfile(path, root / "resources" / f"{name}.fmu")
        with SSD(root / "SystemStructure.ssd", mode="w") as ssd:
            ssd.name = f"swdelay-{scenario.name}-{description['name']}"
            ssd.version = "1.0"
            system = System(name="loop")
            system.elements = [_component(name, root / "resources" / f"{name}.fmu", values)
                               for name, (_, values) in fmus.items()]
            links = [(PLANT, f"x[{i}]", CONTROLLER, f"x[{i}]") for i in range(1, n + 1)]
            links += [(CONTROLLER, f"u[{j}]", PLANT, f"u[{j}]") for j in range(1, m + 1)]
            links += [(SIGNAL, "sigma", PLANT, "sigma"), (SIGNAL, "sigma", CONTROLLER, "sigma")]
            system.connections = [Connection(start_element=a, start_connector=b,
                                             end_element=c, end_connector=d)
                                  for a, b, c, d in links]
            ssd.system = system
            experiment = DefaultExperiment()
            experiment.start_time, experiment.stop_time = 0.0, T
            experiment.annotations.add_annotation(_step_annotation(h))
            ssd.default_experiment = experiment
        _zip(root, out)
    return out


def _step_annotation(h: float):
    """The OSP annotation that gives libcosim its fixed step (SSP 1.0 has no step size).

    The ``osp`` namespace is declared on the annotation itself: libcosim reads every
    attribute of ``osp:Algorithm`` as an algorithm, a namespace declaration included.
    """
    from lxml import etree as ET
    from pyssp_standard.common_content_ssc import Annotation
    from pyssp_standard.standard import ModelicaStandard

    osp = "http://opensimulationplatform.com/SSP/OSPAnnotations"
    root = ET.Element(f"{{{ModelicaStandard.namespaces['ssc']}}}Annotation",
                      attrib={"type": OSP_ANNOTATION}, nsmap={"osp": osp})
    algo = ET.SubElement(root, f"{{{osp}}}Algorithm")
    ET.SubElement(algo, f"{{{osp}}}FixedStepAlgorithm", baseStepSize=repr(float(h)))
    return Annotation(root)


def validate_ssd(path) -> None:
    """Validate an SSD (or the SSD inside an ``.ssp``) against the SSP 1.0 schemas.

    Raises
    ------
    ConfigurationError
        Naming the file and the schema violation.
    """
    from lxml import etree as ET
    from pyssp_standard.standard import ModelicaStandard

    path = Path(path)
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as zf:
                data = zf.read("SystemStructure.ssd")
        else:
            data = path.read_bytes()
        doc = ET.fromstring(data)
        schema = ET.XMLSchema(ET.parse(str(ModelicaStandard.schemas["ssd"])))
    except (OSError, KeyError, zipfile.BadZipFile, ET.XMLSyntaxError) as exc:
        raise ConfigurationError(f"{path}: cannot read the SSD: {exc}") from exc
    if not schema.validate(doc):
        raise ConfigurationError(f"{path}: not a valid SSP 1.0 SSD: {schema.error_log.last_error}")


def _zip(root: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.parent / f".{target.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.part"
    try:
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for path in sorted(p for p in root.rglob("*") if p.is_file()):
                zf.write(path, path.relative_to(root).as_posix())
        os.replace(partial, target)
    finally:
        if partial.exists():
            partial.unlink()
