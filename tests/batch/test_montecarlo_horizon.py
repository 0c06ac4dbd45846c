"""A Monte Carlo sample draws its own switching signal, so the scenario's fixed signal
does not bound its horizon; a sweep (which runs that signal) is still refused beyond it.

The paper's signal (``orchestrator/data/paper_switching_signal.csv``) has its last
switch at 14.173 s: with tau_bar_d = 3 every T > 17.173 s makes its last interval too long.
"""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.batch import RunSpec, ScenarioRunner, montecarlo_specs, run_batch
from orchestrator.batch.runner import monte_carlo_signal, scenario_of
from orchestrator.store import RunStore
from swdelay.errors import ConfigurationError

LONG = {"simulation.T": 18.0}
TOO_LONG = "signal: interval 9 [14.173, 18) lasts 3.827 > tau_bar_d = 3"


def test_a_sweep_beyond_the_scenario_signal_is_still_refused():
    with pytest.raises(ConfigurationError) as info:
        ScenarioRunner().prepare(RunSpec("paper", LONG))
    assert TOO_LONG in info.value.problems


def test_a_monte_carlo_sample_beyond_the_scenario_signal_is_prepared_and_its_signal_is_admissible():
    runner = ScenarioRunner()
    spec = RunSpec("paper", LONG, seed=3, sample=0)
    task = runner.prepare(spec)
    assert task.info["T"] == 18.0
    scenario = scenario_of(task.content, spec)
    signal = monte_carlo_signal(scenario, spec)
    cfg = scenario.signal_config
    assert (cfg.tau_d, cfg.tau_bar_d) == (0.9, 3.0)
    # the drawn signal covers T + D_c and every complete dwell is admissible
    assert signal.problems(cfg.tau_d, cfg.tau_bar_d, scenario.n_modes, 19.0) == []
    dwell = np.diff(np.asarray(signal.instants, dtype=float))
    assert dwell.size and (dwell >= 0.9 - 1e-9).all() and (dwell <= 3.0 + 1e-9).all()
    # the content shipped to workers (and so the run id) is the scenario's, untouched
    assert task.content == runner.content("paper")[0]
    assert "instants" in task.content["signal"]


def test_a_monte_carlo_batch_runs_beyond_the_scenario_signal(tmp_path):
    specs = montecarlo_specs("paper", 1, controllers=("U1",), overrides=LONG)
    report = run_batch(specs, out_dir=tmp_path / "mc")
    assert report.statuses == {"ok": 1}
    (rec,) = RunStore(tmp_path / "mc").records().values()
    assert rec["attrs"]["T"] == 18.0 and rec["J"] > 0


@pytest.mark.parametrize("overrides, match", [
    # dwell bounds that admit no whole number of steps h = 1e-3
    ({"signal.tau_d": 0.9002, "signal.tau_bar_d": 0.9008}, r"no multiple of h"),
    ({"signal.tau_d": 3.5}, r"signal.tau_d: 3.5 > signal.tau_bar_d = 3"),
])
def test_the_dwell_bounds_of_a_monte_carlo_are_still_checked_up_front(tmp_path, overrides,
                                                                      match):
    specs = montecarlo_specs("paper", 2, controllers=("U2",), overrides=LONG | overrides)
    with pytest.raises(ConfigurationError, match=match):
        run_batch(specs, out_dir=tmp_path / "mc")
    assert not (tmp_path / "mc").exists()


def test_a_typo_in_the_signal_section_of_a_monte_carlo_is_still_reported(tmp_path):
    """Only the fixed signal's source is not read: its other keys are still validated."""
    from pathlib import Path

    import orchestrator

    shipped = Path(orchestrator.__file__).parent / "scenarios" / "paper.toml"
    data = (shipped.parent.parent / "data" / "paper_switching_signal.csv").resolve()
    text = shipped.read_text().replace('file = "../data/paper_switching_signal.csv"',
                                       f'file = "{data}"\ntau_dd = 0.5')
    assert "tau_dd" in text
    scenario = tmp_path / "typo.toml"
    scenario.write_text(text)
    specs = montecarlo_specs(str(scenario), 1, controllers=("U1",),
                             overrides={"simulation.T": 0.1})
    with pytest.raises(ConfigurationError, match=r"signal.tau_dd: unknown key"):
        run_batch(specs, out_dir=tmp_path / "mc")
    assert not (tmp_path / "mc").exists()
