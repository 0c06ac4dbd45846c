"""Build and run ``fmu_dostep.c``: the plant FMU's doStep timed from C (no importer).

The driver writes the FMU's own flat source tree (``fmus.build.write_sources``: C files,
headers and a ``plant_config.h`` with the dimensions and start values), compiles it with
``fmu_dostep.c`` into one executable using the FMU's compiler flags (minus those for a
shared library), and parses the two medians it prints.
"""

from __future__ import annotations

import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
#: The FMU's own flags that only make sense for a shared library.
SHARED_ONLY = ("-fPIC", "-shared", "-fvisibility=hidden")


@dataclass(frozen=True)
class DoStepTiming:
    """Nanoseconds per step measured from C.

    Attributes
    ----------
    dostep_ns : float
        ``fmi2DoStep`` alone (median over repeats of the mean per step).
    loop_ns : float
        ``fmi2SetInteger`` + ``fmi2SetReal`` + ``fmi2DoStep`` + two ``fmi2GetReal``.
    """

    dostep_ns: float
    loop_ns: float


def stable_spec(p: int = 3, D: float = 1.0):
    """A 2-state, 1-input plant with p stable modes (so no input keeps |x| bounded)."""
    from fmus.spec import PlantSpec

    base = np.array([[-1.0, 0.5], [0.0, -2.0]])
    A = np.stack([base * (1.0 + 0.05 * i) for i in range(p)])
    B = np.stack([np.array([[0.0], [1.0 + 0.05 * i]]) for i in range(p)])
    return PlantSpec(A, B, D, x0=np.array([1.0, -1.0]))


def build(spec, dest: Path) -> Path:
    """Compile ``fmu_dostep.c`` with the plant sources for ``spec``; return the executable."""
    from fmus import build as fb
    from fmus import packaging

    src = dest / "sources"
    fb.write_sources(spec, fb.guid_for(spec), src)
    flags = [f for f in fb.CFLAGS if f not in SHARED_ONLY]
    exe = dest / "fmu_dostep"
    cmd = [packaging.compiler(), *flags, f"-I{src}", str(HERE / "fmu_dostep.c"),
           *(str(src / c) for c in fb.C_SOURCES), "-o", str(exe), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"compiling fmu_dostep failed ({' '.join(cmd)}):\n{proc.stderr}")
    return exe


def time_dostep(h: float = 1e-3, D: float = 1.0, steps: int = 200_000, repeats: int = 7,
                switch_every: int = 1500, p: int = 3) -> DoStepTiming:
    """Time doStep of the n = 2, m = 1 plant with the repeated step ``h``.

    Parameters
    ----------
    h, D : float
        Step and delay (D = 1000 h by default: one input piece per step).
    steps, repeats : int
        Steps per repeat and repeats (median reported).
    switch_every : int
        sigma cycles through the p modes every this many steps (the paper switches every
        0.9-2.5 s).
    p : int
        Number of modes.

    Returns
    -------
    DoStepTiming
    """
    with tempfile.TemporaryDirectory(prefix="swdelay-dostep-") as tmp:
        exe = build(stable_spec(p, D), Path(tmp))
        proc = subprocess.run([str(exe), repr(h), str(steps), str(repeats), str(switch_every)],
                              capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"fmu_dostep failed: {proc.stderr.strip()}")
    values = dict(line.split() for line in proc.stdout.splitlines())
    return DoStepTiming(float(values["dostep_ns"]), float(values["loop_ns"]))


if __name__ == "__main__":
    print(time_dostep())
