"""The default runner: scenario content -> plant FMU -> CoSimulation, on any worker.

The driver (:meth:`ScenarioRunner.prepare`) reads each scenario file once per batch,
turns it into *content* (the parsed TOML, with a ``signal.file`` CSV inlined as
``signal.instants``/``signal.modes``), validates it once per distinct set of overrides,
and puts the content into every task. The worker (:func:`simulate_task`) applies the
overrides to that content, so it never reads a file the driver resolved: a relative
scenario path works on any worker, and editing the file during a batch changes nothing
that is stored. The plant FMU is built (or found in the worker's own cache) from the
installed ``fmus`` package; the run id carries its identity, not a path.
"""

from __future__ import annotations

import socket
from typing import Any

import numpy as np

from orchestrator.batch.identity import fmu_identity
from orchestrator.batch.spec import RunSpec, _overrides_json, digest_of
from orchestrator.batch.tasks import MismatchError, Task
from swdelay.errors import ConfigurationError

#: Overrides a batch cannot take: they name files, and workers read none.
FILE_KEYS = ("signal.file",)


def scenario_content(source) -> dict:
    """The content of a scenario (shipped name or TOML path) as shipped to workers.

    The parsed TOML dict; a ``signal.file`` is read here (relative to the TOML file) and
    replaced by its instants and modes, so the content is self-contained.
    """
    from orchestrator.scenario import read_toml, resolve_source
    from orchestrator.scenario_sections import signal_from_file

    path = resolve_source(source)
    raw = read_toml(path)
    signal = raw.get("signal")
    if isinstance(signal, dict) and "file" in signal:
        sig = signal_from_file(signal["file"], path.parent)
        raw["signal"] = {k: v for k, v in signal.items() if k != "file"} | {
            "instants": [float(t) for t in sig.instants], "modes": [int(m) for m in sig.modes]}
    return raw


def _drawn_signal_section(raw: dict) -> dict:
    """``raw`` with the source of its ``[signal]`` replaced by a random draw.

    A Monte Carlo sample never runs the scenario's own switching signal (it draws one with
    :func:`monte_carlo_signal`), so that signal is not checked against the sample's
    horizon: a fixed signal shorter than ``simulation.T`` (the paper's ends its last
    admissible interval at 17.17 s) would refuse every ``T`` beyond it. The source keys
    (``file``, ``instants`` + ``modes``, ``random``) become ``random = 0``, a signal drawn
    as the sample's is (the same ``signal.tau_d`` and ``signal.tau_bar_d`` on the grid h),
    so dwell bounds that admit no signal on the grid are still refused; every other key
    of the section stays, so that a typo there (``tau_dd``) or a bad ``first_mode`` is
    still reported. Without both bounds ``raw`` is returned as it is (:func:`scenario_of`
    then names the missing bounds).
    """
    section = raw.get("signal")
    if not isinstance(section, dict) or "tau_d" not in section or "tau_bar_d" not in section:
        return raw
    kept = {k: v for k, v in section.items() if k not in ("file", "instants", "modes", "random")}
    return {**raw, "signal": {**kept, "random": 0}}


def compiled_problem(controller_type: str) -> str | None:
    """Why the compiled engine cannot run the registered law ``controller_type`` (one
    line), or None: :func:`orchestrator.engine.twin_problem` of its class, decided
    without building the law."""
    from controllers import registry
    from orchestrator.engine import twin_problem

    return twin_problem(registry.get(controller_type).cls, controller_type)


def scenario_of(content: dict, spec: RunSpec):
    """The validated :class:`~orchestrator.scenario.Scenario` of content plus overrides.

    The same function on driver and worker, so both build the same scenario. A Monte
    Carlo sample also needs the dwell bounds ``signal.tau_d`` and ``signal.tau_bar_d``;
    its scenario's own switching signal is not validated (the sample draws its own, see
    :func:`_drawn_signal_section`).
    """
    from orchestrator.scenario import Scenario, apply_overrides

    bad = [k for k in FILE_KEYS if k in spec.override_dict]
    if bad:
        raise ConfigurationError(f"{bad[0]}: cannot be overridden in a batch (workers get "
                                 "the scenario's content, never a path); set it in the "
                                 "scenario file")
    raw = apply_overrides(content, spec.override_dict)
    if spec.sample is not None:
        raw = _drawn_signal_section(raw)
    scenario = Scenario.from_dict(raw)
    cfg = scenario.signal_config
    if spec.sample is not None and (cfg.tau_d is None or cfg.tau_bar_d is None):
        raise ConfigurationError("signal.tau_d, signal.tau_bar_d: a Monte Carlo sample "
                                 "draws its signal with these dwell bounds; set both")
    return scenario


class ScenarioRunner:
    """Prepare run specs on the driver and simulate them on workers.

    ``prepare`` reads each scenario once and validates each distinct (scenario, overrides)
    once; ``__call__`` simulates one task, reusing one
    :class:`~orchestrator.cosim.CoSimulation` per FMU identity in each worker process.
    """

    def __init__(self):
        self._contents: dict[str, tuple[dict, str]] = {}
        self._checked: dict[tuple, dict | ConfigurationError] = {}
        self._compiled: dict[str, str | None] = {}

    def __getstate__(self):
        return {}  # workers need none of the driver's caches

    def __setstate__(self, state):
        self.__init__()

    def content(self, source: str) -> tuple[dict, str]:
        """(content, digest) of a scenario, read once per runner."""
        if source not in self._contents:
            content = scenario_content(source)
            self._contents[source] = (content, digest_of(content))
        return self._contents[source]

    def prepare(self, spec: RunSpec) -> Task:
        """The :class:`Task` of ``spec``.

        Raises
        ------
        ConfigurationError
            If the scenario cannot be read, the overrides make it invalid, or the spec's
            engine cannot run its controller (:func:`compiled_problem`).
        """
        content, sha = self.content(spec.scenario)
        key = (sha, _overrides_json(spec.overrides), spec.sample is None)
        if key not in self._checked:
            try:
                scenario = scenario_of(content, spec)
            except ConfigurationError as exc:
                self._checked[key] = exc
            else:
                c = scenario.controller_config
                dims = tuple(scenario.plant.dims)
                self._checked[key] = {"controller": c.type, "use_dwell_time": c.use_dwell_time,
                                      "dims": dims, "cost_method": "exact",
                                      "T": scenario.simulation.T, "fmu": fmu_identity(dims)}
        checked = self._checked[key]
        if isinstance(checked, ConfigurationError):
            raise checked
        if spec.engine == "compiled":
            kind = checked["controller"]
            if kind not in self._compiled:
                self._compiled[kind] = compiled_problem(kind)
            if self._compiled[kind]:
                raise ConfigurationError(self._compiled[kind])
        return Task.make(spec, content, checked["fmu"], checked, sha)  # info shared

    def __call__(self, task: Task):
        return simulate_task(task)


def monte_carlo_signal(scenario, spec: RunSpec):
    """The random switching signal of Monte Carlo sample ``spec.sample``.

    Dwell times uniform (in whole steps) on [tau_d, tau_bar_d], drawn over [0, T + D_c]
    so that the exact predictor's look-ahead also sees an admissible signal, from the
    generator ``default_rng(SeedSequence(seed).spawn(N)[sample])``.
    """
    from orchestrator.signals import SwitchingSignal

    cfg, sim = scenario.signal_config, scenario.simulation
    rng = np.random.default_rng(spec.signal_seed())
    return SwitchingSignal.random(scenario.n_modes, cfg.tau_d, cfg.tau_bar_d,
                                  sim.T + scenario.controller_delay, rng, grid=sim.h)


_COSIMS: dict[str, tuple[Any, str]] = {}
_SCENARIOS: dict[tuple, Any] = {}
_DESIGNS: dict[tuple, Design] = {}
_CACHE_SIZE = 64


def cosimulation(task: Task):
    """(CoSimulation, .fmu sha256) of this process for the task's FMU identity.

    The worker builds the FMU from its own installed ``fmus`` package (or finds it in its
    own cache, ``$SWDELAY_CACHE``); one extraction and one instance per identity and
    process, reused across runs (``CoSimulation.run`` resets it).
    """
    if task.fmu not in _COSIMS:
        from fmus.build import build_plant_fmu
        from orchestrator.cosim import CoSimulation
        from orchestrator.store import sha256_file

        dims = tuple(task.info["dims"])
        mine = fmu_identity(dims)
        if mine != task.fmu:
            raise MismatchError(f"plant FMU identity on {socket.gethostname()} is "
                                f"{mine[:12]}; the batch expects {task.fmu[:12]}")
        path = build_plant_fmu(*dims)
        _COSIMS[task.fmu] = (CoSimulation(path), sha256_file(path))
    return _COSIMS[task.fmu]


def _key(task: Task) -> tuple:
    return (task.scenario_sha256, _overrides_json(task.spec.overrides),
            task.spec.sample is None)


def _scenario(task: Task):
    key = _key(task)
    if key not in _SCENARIOS:
        if len(_SCENARIOS) > _CACHE_SIZE:
            _SCENARIOS.clear()
        _SCENARIOS[key] = scenario_of(task.content, task.spec)
    return _SCENARIOS[key]


class Design:
    """One scenario's designed controller, reused by every run of it in this worker.

    The samples of a Monte Carlo differ only in their switching signal: the gains (pole
    placement), the averages (8)-(9), the coefficient tables and the compiled twin are
    those of the scenario and its overrides. A law that does not read the signal (U1, U2,
    state feedback, ...) is built once and reset by each run (``CoSimulation.run`` calls
    ``reset``); a law that does (``needs_signal``: the exact predictor) gets each run's
    signal -- the Python law by its ``with_signal`` (the tables of the first sample's
    law shared; a third-party law without one is rebuilt by the scenario), the compiled
    twin by :meth:`fmus.controller.CompiledController.with_signal` from the same
    zero-order holds, without the Python law. ``tests/engine/test_worker_cache.py``
    checks that the records and series equal those of uncached runs bit for bit.
    """

    def __init__(self, scenario):
        from controllers import registry

        self.scenario = scenario
        self.needs_signal = registry.get(scenario.controller_config.type).needs_signal
        self._python = None
        self._twin = None
        self._describe = None
        self._start_values = scenario.start_values()

    @property
    def start_values(self) -> dict:
        """The plant FMU's start values (a copy: the run may not change the design's)."""
        return dict(self._start_values)

    def python(self, signal):
        """The Python controller for a run on ``signal``: for a look-ahead law with a
        ``with_signal`` method (:meth:`controllers.exact.ExactPredictor.with_signal`), the
        first sample's law moved to this signal, its tables shared."""
        if self.needs_signal:
            if callable(getattr(self._python, "with_signal", None)):
                return self._python.with_signal(signal)
            law = self.scenario.controller(signal=signal)
            if self._python is None:
                self._python = law
            return law
        if self._python is None:
            self._python = self.scenario.controller()
        return self._python

    def compiled(self, signal):
        """(compiled twin, the Python law's ``describe()``) for a run on ``signal``."""
        from orchestrator.engine import compiled_twin

        if self._twin is None:
            python = self.python(signal)
            self._twin, self._describe = compiled_twin(python), python.describe()
            return self._twin, self._describe
        if not self.needs_signal:
            return self._twin, self._describe
        describe = dict(self._describe)
        describe["signal"] = {
            "instants": np.asarray(signal.instants, dtype=float).reshape(-1).tolist(),
            "modes": np.asarray(signal.modes).reshape(-1).tolist()}
        return self._twin.with_signal(signal), describe


def design(task: Task) -> Design:
    """The :class:`Design` of the task's scenario and overrides in this process."""
    key = _key(task)
    if key not in _DESIGNS:
        if len(_DESIGNS) > _CACHE_SIZE:
            _DESIGNS.clear()
        _DESIGNS[key] = Design(_scenario(task))
    return _DESIGNS[key]


def clear_caches() -> None:
    """Forget this process's scenarios, designs and co-simulations (tests, benchmarks)."""
    _SCENARIOS.clear()
    _DESIGNS.clear()
    for cosim, _ in _COSIMS.values():
        cosim.close()
    _COSIMS.clear()


def simulate_task(task: Task):
    """Worker side of :class:`ScenarioRunner`: simulate one task, return the result.

    The prediction column is recorded only when the series are kept (``decimated`` and
    ``full`` storage); a ``summary`` record never reads it.
    """
    plan = design(task)
    scenario = plan.scenario
    signal = (monte_carlo_signal(scenario, task.spec) if task.spec.sample is not None
              else scenario.signal())
    attrs = {"run_id": task.run_id}
    if task.spec.engine == "compiled":
        controller, attrs["controller"] = plan.compiled(signal)
    else:
        controller = plan.python(signal)
    sim = scenario.simulation
    cosim, fmu_sha = cosimulation(task)
    attrs["fmu_sha256"] = fmu_sha
    return cosim.run(controller, signal, sim.h, sim.T, start_values=plan.start_values,
                     timeout=sim.timeout, attrs=attrs, engine=task.spec.engine,
                     record_prediction=task.store != "summary")
