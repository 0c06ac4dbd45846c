"""Exact stability of the sampled closed loop: frozen modes, periodic switching, dwell maps.

With the exact (ZOH) discretisation every controller of :mod:`controllers.predictors` (and
:mod:`controllers.exact`) is linear in x_k and its stored inputs, so the closed loop is a
finite-dimensional linear system on z_k = (x_k, u_{k-1}, ..., u_{k-L}) (:mod:`.lifted`),
built from the controllers' own coefficient tables (:mod:`.laws`, the one module that
reads controller internals).

- :mod:`.frozen`: a mode held for ever: spectral radius, rate, delay-mismatch margins.
- :mod:`.periodic`: periodic signals, monodromy radii, the (tau_d, bar tau_d) map.
- :mod:`.analysis`: the whole analysis of a scenario (``stability.json``).
- :mod:`.report`: the JSON file, the figures, ``stability.md`` and
  :func:`~.report.reproduce_section` for the reproduce report.
"""

from orchestrator.stability.analysis import Settings, analyse
from orchestrator.stability.report import reproduce_section

__all__ = ["Settings", "analyse", "reproduce_section"]
