"""Timing of the exact stability analysis, with ratios against baselines in the same run.

    python3 benchmarks/stability.py            # the whole paper analysis + the ratios
    python3 benchmarks/stability.py --quick    # coarse steps (a smoke run, ~30 s)

Baselines, each measured in this process on the same problem:

- frozen-mode rho at h = 1e-3: dense ``numpy.linalg.eigvals`` of the 1002 x 1002 lifted
  matrix against ARPACK on the sparse power operator (:mod:`orchestrator.stability.frozen`);
- one periodic monodromy at the map's step: the product of every lifted step over the
  period (sparse @ dense, step by step) against the interval transfers (dwell-window
  products and cached frozen powers, :class:`orchestrator.stability.periodic.IntervalTransfers`)
  once they are built (the map reuses them for every signal).

The machine is shared: read the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from orchestrator.scenario import Scenario  # noqa: E402
from orchestrator.stability import analysis  # noqa: E402
from orchestrator.stability.build import scenario_law  # noqa: E402
from orchestrator.stability.frozen import frozen_matrix, spectral_radius  # noqa: E402
from orchestrator.stability.lifted import LiftedLoop, LiftedPlant  # noqa: E402
from orchestrator.stability.periodic import IntervalTransfers, monodromy_rate  # noqa: E402


def _best(fn, repeats=3):
    times = []
    out = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def frozen_ratio(sc, h):
    plant = LiftedPlant.from_modes(sc.plant.A, sc.plant.B, 1.0, h)
    T = frozen_matrix(scenario_law(sc, "U1", h), plant, 0)
    t_dense, ev = _best(lambda: np.linalg.eigvals(T.toarray()), 2)
    t_arpack, (rho, _) = _best(lambda: spectral_radius(T, h), 3)
    agree = abs(rho - np.max(np.abs(ev)))
    return T.shape[0], t_dense, t_arpack, agree


def monodromy_ratio(sc, h, modes=(0, 2), dwells=(3.0, 2.5), tau_d=0.9):
    plant = LiftedPlant.from_modes(sc.plant.A, sc.plant.B, 1.0, h)
    base = scenario_law(sc, "U1", h, tau_d=max(max(dwells), 1.0))
    n_d = int(round(tau_d / h))
    law = base.with_dwell(n_d)
    loop = LiftedLoop(plant, law.lags)
    seq = np.concatenate([np.full(int(round(d / h)), m) for m, d in zip(modes, dwells)])

    def stepwise():
        M = np.eye(loop.dim)
        for k in range(len(seq)):
            M = np.asarray(loop.matrix(law.step_at(seq, k), int(seq[k])) @ M)
        return np.max(np.abs(np.linalg.eigvals(M)))

    grid = sorted({int(round(d / h)) for d in dwells} | {n_d})
    t_build, tr = _best(lambda: IntervalTransfers(base, plant, grid), 1)

    def blocks():
        return monodromy_rate([tr.transfer(s, int(round(d / h)), n_d)
                               for s, d in zip(modes, dwells)], sum(dwells))[0]

    t_step, r1 = _best(stepwise, 2)
    t_block, r2 = _best(blocks, 5)
    return loop.dim, t_step, t_build, t_block, abs(r1 - r2) / r1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="coarse steps (smoke run)")
    args = ap.parse_args(argv)
    sc = Scenario.load("paper")
    if args.quick:
        s = analysis.Settings(h=0.01, margin_h=0.01, map_h=0.05, fine_h=0.025)
        h_frozen = 2e-3
    else:
        s = analysis.Settings()
        h_frozen = 1e-3
    dim, t_dense, t_arpack, agree = frozen_ratio(sc, h_frozen)
    dim2, t_step, t_build, t_block, rel = monodromy_ratio(sc, s.map_h)
    t = time.perf_counter()
    result, _ = analysis.analyse(sc, s)
    wall = time.perf_counter() - t
    tm, per = result["timing"], result["periodic"]
    print("| measurement | case | ours | baseline | baseline/ours |")
    print("|---|---|---:|---:|---:|")
    print(f"| frozen rho, U1 mode 1 | h = {h_frozen:g}, {dim} states | {t_arpack:.3f} s "
          f"(ARPACK) | {t_dense:.3f} s (dense eigvals) | {t_dense / t_arpack:.1f}x |")
    print(f"| periodic monodromy, U1 (1,3; 3, 2.5 s) | h = {s.map_h:g}, {dim2} states | "
          f"{t_block * 1e3:.2f} ms (transfers; built once in {t_build:.2f} s) | "
          f"{t_step * 1e3:.0f} ms (step by step) | {t_step / t_block:.0f}x |")
    print(f"| whole analysis | frozen h = {s.h:g}, margins h = {s.margin_h:g}, map "
          f"{len(s.grid)}x{len(s.grid)} at h = {s.map_h:g}, check h = {s.fine_h:g} | "
          f"{wall:.1f} s | 300 s (target) | {300 / wall:.2f}x |")
    print()
    print(f"parts: frozen {tm['frozen_s']:.1f} s, map {per['timing']['map_s']:.1f} s, "
          f"check {per['timing']['check_s']:.1f} s; "
          f"{sum(m['evaluated'] for m in per['maps'].values())} monodromies; "
          f"ARPACK vs dense |drho| = {agree:.1e}; transfers vs steps rel. drho = {rel:.1e}; "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (shared machine)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
