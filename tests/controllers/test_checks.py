"""The one PBH / Hurwitz / gain check, shared by the predictors and the design tools."""

from __future__ import annotations

import numpy as np
import pytest

from controllers import _checks
from controllers.design import lqr_gains, place_gains
from controllers.predictors import SingleModePredictor, StateFeedback
from swdelay.errors import ConfigurationError
from swdelay.validation import Problems

A = np.array([[[1.0, 1.0], [1.0, 2.0]], [[0.97, 1.15], [1.06, 2.09]]])
B = np.array([[[0.0], [1.0]], [[0.0], [1.05]]])


def _jordan_pairs(count=100, seed=0):
    """(A, B) = (T J T^-1, T b) with J a 2x2 Jordan block at 1 and b = e_1: uncontrollable.

    The left eigenvector w = e_2^T T^-1 satisfies w B = 0, so [A - I, B] has rank 1 in
    exact arithmetic, in every basis T; the computed eigenvalues are only sqrt(eps) close.
    """
    rng = np.random.default_rng(seed)
    J, b = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[1.0], [0.0]])
    for _ in range(count):
        T = rng.normal(size=(2, 2))
        yield T @ J @ np.linalg.inv(T), T @ b


def test_pbh_catches_uncontrollable_defective_eigenvalues_in_any_basis():
    pairs = list(_jordan_pairs())
    assert all(_checks.pbh_failures(a, b, only_unstable=True) for a, b in pairs)
    # the reason for sqrt(eps): a tolerance of 1e-10 |[A, B]| misses some of them
    smallest = [min(np.linalg.svd(np.hstack([a - lam * np.eye(2), b]), compute_uv=False)[-1]
                    for lam in np.linalg.eigvals(a)) / np.linalg.norm(np.hstack([a, b]), 2)
                for a, b in pairs]
    assert max(smallest) > 1e-10
    assert max(smallest) <= _checks.PBH_RTOL


def test_pbh_passes_controllable_pairs_at_any_scale():
    for scale in (1e-9, 1.0, 1e9):
        assert _checks.pbh_failures(A[0] * scale, B[0] * scale, only_unstable=False) == []


def test_predictors_and_design_give_the_same_pbh_verdict_and_message():
    a, b = next(_jordan_pairs())
    A2, B2 = np.stack([A[0], a]), np.stack([B[0], b])
    want = (r"mode 2: \(A\[2\], B\[2\]\) is not stabilizable: eigenvalues 1\S*, 1\S* are "
            "uncontrollable")
    with pytest.raises(ConfigurationError, match=want):
        lqr_gains(A2, B2, np.eye(2), [[1.0]])
    K = np.zeros((2, 1, 2))
    with pytest.raises(ConfigurationError, match=want):
        StateFeedback(A2, B2, K, h=0.01)
    with pytest.raises(ConfigurationError,
                       match=r"mode 2: .* not controllable: eigenvalues 1\S*, 1\S* "):
        place_gains(A2, B2, [-2.0, -3.0])


def test_messages_print_plain_numbers():
    with pytest.raises(ConfigurationError) as info:
        place_gains(A, B, [-2.0, -2.0])          # repeated more than rank B = 1 times
    assert "cannot place poles [-2, -2]" in str(info.value)
    assert "np." not in str(info.value) and "complex128" not in str(info.value)
    problems = Problems()
    _checks.hurwitz(problems, np.diag([1.0 + 2.0j, -1.0]), "M")
    assert problems.messages == ["M is not Hurwitz: eigenvalue 1+2j has real part >= 0"]
    K = np.array([[[-13.0, -8.0]], [[-13.0, -8.0]]])
    with pytest.raises(ConfigurationError, match=r"mode: 5 is not a mode number in 1\.\.2$"):
        SingleModePredictor(A, B, K, mode=np.int64(5), delay=0.1, h=0.01)
    ctrl = StateFeedback(A, B, K, h=0.01)
    with pytest.raises(ConfigurationError, match=r"^sigma at t = 0\.0: expected an integer "
                                                 r"mode, got 1\.5$"):
        ctrl(np.float64(0.0), [0.0, 0.0], np.float64(1.5))


@pytest.mark.parametrize("value, text", [(np.complex128(-2 + 0j), "-2"),
                                         (np.float64(1.5e-9), "1.5e-09"),
                                         (-1 - 2j, "-1-2j")])
def test_plain(value, text):
    assert _checks.plain(value) == text
