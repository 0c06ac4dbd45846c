"""SwitchingSignal: evaluation, validation messages, random draws, CSV, grid handling."""

import numpy as np
import pytest

from orchestrator.signals import SwitchingSignal
from swdelay.errors import ConfigurationError


def test_mode_at_is_right_continuous_and_vectorised():
    s = SwitchingSignal([0.0, 1.0, 2.5], [1, 3, 2])
    assert s.mode_at(0.0) == 1
    assert s.mode_at(0.999) == 1
    assert s.mode_at(1.0) == 3
    assert s.mode_at(100.0) == 2
    np.testing.assert_array_equal(s.mode_at(np.array([0.5, 1.0, 2.4, 2.5])), [1, 3, 3, 2])
    assert s.last_switch(2.0) == 1.0
    np.testing.assert_array_equal(s.last_switch(np.array([0.2, 3.0])), [0.0, 2.5])


def test_mode_at_hits_switch_on_grid_points_despite_rounding():
    s = SwitchingSignal.paper()
    assert s.mode_at(1826 * 1e-3) == 3
    assert s.mode_at(1825 * 1e-3) == 1
    sig = s.modes_on_grid(1e-3, 10_000)
    assert sig[1825] == 1 and sig[1826] == 3 and sig[3540] == 2


def test_paper_signal_satisfies_the_paper_dwell_bounds():
    s = SwitchingSignal.paper()
    assert s.instants[0] == 0.0 and s.modes[0] == 1
    assert s.problems(tau_d=0.9, tau_bar_d=3.0, n_modes=3, horizon=10.0) == []
    assert s.on_grid(1e-3)


def test_validate_names_the_offending_interval():
    s = SwitchingSignal([0.0, 1.826, 2.1, 6.0], [1, 3, 2, 1])
    with pytest.raises(ConfigurationError,
                       match=r"interval 2 \[1.826, 2.1\) lasts 0.274 < tau_d = 0.9"):
        s.validate(tau_d=0.9)
    with pytest.raises(ConfigurationError, match=r"interval 3 \[2.1, 6\) lasts 3.9 > tau_bar_d"):
        s.validate(tau_d=0.2, tau_bar_d=3.0)


def test_validate_reports_every_problem_and_mode_range():
    s = SwitchingSignal([0.0, 0.1, 0.2], [1, 4, 2])
    with pytest.raises(ConfigurationError) as info:
        s.validate(tau_d=0.5, n_modes=3)
    assert len(info.value.problems) == 3
    assert "mode 4 out of range 1..3" in str(info.value)


def test_last_interval_cut_by_horizon_may_be_short_but_not_long():
    s = SwitchingSignal([0.0, 1.0], [1, 2])
    assert s.problems(tau_d=0.9, tau_bar_d=3.0, horizon=1.2) == []
    assert "lasts 4 > tau_bar_d" in s.problems(tau_d=0.9, tau_bar_d=3.0, horizon=5.0)[0]


@pytest.mark.parametrize("instants, modes, match", [
    ([0.5, 1.0], [1, 2], "first instant must be 0.0"),
    ([0.0, 1.0, 1.0], [1, 2, 1], "is not after"),
    ([0.0, 1.0], [1], "2 instants but 1 modes"),
    ([0.0, 1.0], [1, 0], "1-based"),
    ([0.0, 1.0], [1, 1.5], "integers"),
    ([0.0, np.nan], [1, 2], "finite"),
])
def test_malformed_signals_are_rejected(instants, modes, match):
    with pytest.raises(ConfigurationError, match=match):
        SwitchingSignal(instants, modes)


def test_random_never_repeats_keeps_grid_and_dwell_bounds():
    rng = np.random.default_rng(7)
    for _ in range(20):
        s = SwitchingSignal.random(3, 0.9, 3.0, 50.0, rng, grid=1e-3)
        assert np.all(np.diff(s.modes) != 0)
        assert s.on_grid(1e-3)
        assert s.problems(0.9, 3.0, 3, horizon=50.0) == []
        assert s.instants[-1] < 50.0


def test_random_is_reproducible_from_a_seed_and_uniform_over_the_dwell_range():
    a = SwitchingSignal.random(2, 1.0, 2.0, 2000.0, 3, grid=0.5)
    assert a == SwitchingSignal.random(2, 1.0, 2.0, 2000.0, 3, grid=0.5)
    dwell = np.diff(a.instants)
    assert set(np.round(dwell, 9)) == {1.0, 1.5, 2.0}
    counts = np.array([np.sum(np.isclose(dwell, d)) for d in (1.0, 1.5, 2.0)])
    assert np.all(np.abs(counts / counts.sum() - 1 / 3) < 0.06)


def test_random_rejects_an_empty_dwell_range():
    with pytest.raises(ConfigurationError, match="no multiple of h"):
        SwitchingSignal.random(2, 0.11, 0.19, 10.0, 0, grid=0.2)


def test_csv_round_trip(tmp_path):
    s = SwitchingSignal([0.0, 0.1 + 0.2, 2.0], [2, 1, 3])
    path = tmp_path / "sig.csv"
    s.to_csv(path)
    assert path.read_text().splitlines()[0] == "time,mode"
    assert SwitchingSignal.from_csv(path) == s


def test_csv_with_a_bad_header_or_row(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("t,m\n0,1\n")
    with pytest.raises(ConfigurationError, match="expected the header 'time,mode'"):
        SwitchingSignal.from_csv(path)
    path.write_text("time,mode\n0,1\n1.0,two\n")
    with pytest.raises(ConfigurationError, match=r"bad.csv:3: cannot read"):
        SwitchingSignal.from_csv(path)


def test_off_grid_instants_are_named_and_snap_warns():
    s = SwitchingSignal([0.0, 1.0005, 2.0], [1, 2, 1])
    assert s.off_grid(1e-3) == [1.0005]
    assert not s.on_grid(1e-3)
    with pytest.raises(ConfigurationError, match=r"1.0005 not on the grid h = 0.001"):
        s.grid_steps(1e-3)
    with pytest.warns(UserWarning, match="snapped 1 switching instant"):
        snapped = s.snap(1e-3)
    assert snapped.on_grid(1e-3)
    assert abs(snapped.instants[1] - 1.0005) <= 0.5e-3 + 1e-12


def test_signal_is_immutable():
    s = SwitchingSignal([0.0, 1.0], [1, 2])
    with pytest.raises(ValueError):
        s.instants[0] = 3.0
    with pytest.raises(AttributeError):
        s.modes = np.array([1])
