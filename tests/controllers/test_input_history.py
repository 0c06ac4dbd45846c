"""The predictors' input ring buffer reads what the formulas define, lazy or not.

Oracle: the definition in ``controllers._tables.InputHistory``: at step k, formula index
j reads the output u_(j - shift); a formula index below 0, or an output index below 0,
reads the constant u_history; an output not yet computed (index >= k) reads 0. Every
window the formulas can read at step k (indices k - N .. k - e, e = 0 for the compat
scheme, which reads index k, else 1) is checked after ``begin_step`` (where the history
is lazy) and again after ``end_step``, as a lazily evaluated prediction reads it, for
arrays and for the lists of floats of the float path.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from controllers._tables import InputHistory

N, STEPS = 7, 40


def _expected(j, k, shift, outputs, u_history):
    out = j - shift
    if j < 0 or out < 0:
        return u_history
    if out >= k:
        return np.zeros_like(u_history)
    return outputs[out]


@pytest.mark.parametrize(("shift", "reads_k", "m", "floats"),
                         list(itertools.product([0, 3, -2], [True, False], [1, 2],
                                                [False, True])))
def test_every_window_reads_the_defined_inputs(shift, reads_k, m, floats):
    hist = InputHistory(m, N, shift, reads_k=reads_k)
    assert hist.lazy == (reads_k or shift < 0)
    if floats:
        hist.use_floats()
    rng = np.random.default_rng(1)
    u_history = rng.normal(size=m)
    hist.reset(u_history)
    e = 0 if reads_k else 1
    outputs = rng.normal(size=(STEPS, m))
    for k in range(STEPS):
        if hist.lazy:
            hist.begin_step(k)
        for when in ("step", "after"):
            ja, jb = k - N, k - e
            want = np.concatenate([_expected(j, k, shift, outputs, u_history)
                                   for j in range(ja, jb + 1)])
            assert np.array_equal(hist.window(ja, jb), want), (k, when)
            if floats:
                assert hist.value_floats(jb) == want[-m:].tolist()
            if when == "step":
                u = outputs[k].tolist() if floats else outputs[k].copy()
                hist.end_step(k, u)


def test_an_immediate_history_pickles_and_continues():
    import pickle

    hist = InputHistory(1, N, 0, reads_k=False)
    hist.use_floats()
    hist.reset(np.zeros(1))
    for k in range(10):
        hist.end_step(k, [float(k + 1)])
    twin = pickle.loads(pickle.dumps(hist))
    for h in (hist, twin):
        h.end_step(10, [11.0])
    assert np.array_equal(twin.window(4, 10), hist.window(4, 10))
    assert twin.window(4, 10).tolist() == [5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]
