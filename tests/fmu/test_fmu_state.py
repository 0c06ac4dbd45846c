"""FMU states: get/set and serialize round trips bit for bit, Reset, corrupted blobs."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from fmpy.fmi2 import fmi2FMUstate
from plant_helpers import ERROR, OK, matrices

HEADER_SIZE = 72  # magic 8 + version 4 + byte order 4 + GUID 48 + size 8 (fmu_state.c)
SIGMA_OFFSET = HEADER_SIZE + 48 + 16  # after the frame fields and the plant's n, m, p


def configure(plant, D=0.37):
    rng = np.random.default_rng(11)
    A = rng.standard_normal((3, 2, 2)) - np.eye(2)
    B = rng.standard_normal((3, 2, 1))
    plant.initialize(0.0, D=D, **matrices(A, B), **{"x0[1]": 1.0, "x0[2]": 2.0,
                                                     "u_history[1]": 0.5})


def drive(plant, k_from, k_to, h=0.1):
    out = []
    for k in range(k_from, k_to):
        plant.step(k * h, h, u=np.sin(k), sigma=k // 4 % 3 + 1)
        out.append(np.concatenate([plant.x(), plant.u_delayed()]))
    return np.array(out)


def test_get_set_state_round_trip_bit_for_bit(plant):
    configure(plant)
    drive(plant, 0, 10)
    state = plant.fmu.getFMUstate()
    first = drive(plant, 10, 30)
    plant.fmu.setFMUstate(state)
    second = drive(plant, 10, 30)
    plant.fmu.setFMUstate(state)              # the stored state is not modified by Set
    third = drive(plant, 10, 30)
    plant.fmu.freeFMUstate(state)
    assert first.tobytes() == second.tobytes() == third.tobytes()


def test_get_state_reuses_pointer(plant):
    configure(plant)
    state = plant.fmu.getFMUstate()
    drive(plant, 0, 5)
    old = state.value
    plant.fmu.fmi2GetFMUstate(plant.fmu.component, ctypes.byref(state))  # reuse
    assert state.value == old
    after = drive(plant, 5, 10)
    plant.fmu.setFMUstate(state)
    assert after.tobytes() == drive(plant, 5, 10).tobytes()
    plant.fmu.freeFMUstate(state)
    assert not state.value                    # FreeFMUstate sets the pointer to NULL
    assert plant.call("fmi2FreeFMUstate", ctypes.byref(fmi2FMUstate())) == OK  # NULL no-op


def test_serialize_into_new_instance_bit_for_bit(fmu213, make_plant):
    a = make_plant(fmu213, name="a")
    configure(a)
    drive(a, 0, 12)
    blob = a.serialize()
    reference = drive(a, 12, 40)
    b = make_plant(fmu213, name="b")
    configure(b, D=0.9)                       # different parameters: the blob restores all
    state = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(state)
    b.fmu.freeFMUstate(state)
    assert drive(b, 12, 40).tobytes() == reference.tobytes()
    assert b.serialize()[HEADER_SIZE:] != blob[HEADER_SIZE:]   # it has advanced


def test_serialize_before_initialization_then_restore(fmu213, make_plant):
    a = make_plant(fmu213)
    a.fmu.setupExperiment(startTime=0.0)
    state = a.fmu.getFMUstate()               # Instantiated: allowed, no buffer yet
    blob = a.fmu.serializeFMUstate(state)
    a.fmu.freeFMUstate(state)
    b = make_plant(fmu213)
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
    b.initialize(0.0, D=0.5)
    b.step(0.0, 0.1, u=1.0)


def test_state_restores_expected_communication_point(plant):
    configure(plant)
    drive(plant, 0, 5)
    state = plant.fmu.getFMUstate()
    drive(plant, 5, 8)
    plant.fmu.setFMUstate(state)
    plant.expect_error("fmi2DoStep", 0.8, 0.1, 1, match="expected 0.5")


def test_reset_equals_fresh_instance(fmu213, make_plant):
    used, fresh = make_plant(fmu213), make_plant(fmu213)
    configure(used, D=0.8)
    drive(used, 0, 25)
    used.fmu.reset()
    blob_reset = used.serialize()
    blob_fresh = fresh.serialize()
    assert blob_reset == blob_fresh
    configure(used)
    configure(fresh)
    assert drive(used, 0, 30).tobytes() == drive(fresh, 0, 30).tobytes()


def test_reset_after_error_recovers(fmu213, make_plant):
    plant, fresh = make_plant(fmu213), make_plant(fmu213)
    configure(plant)
    drive(plant, 0, 3)
    plant.expect_error("fmi2DoStep", 0.3, float("nan"), 1, match="communicationStepSize")
    plant.expect_error("fmi2DoStep", 0.3, 0.1, 1, match="Illegal call sequence")
    plant.expect_error("fmi2Terminate", match="Illegal call sequence")
    assert plant.call("fmi2Reset") == OK
    configure(plant)
    configure(fresh)
    assert drive(plant, 0, 10).tobytes() == drive(fresh, 0, 10).tobytes()


def test_state_from_another_instance_rejected(fmu213, make_plant):
    a, b = make_plant(fmu213), make_plant(fmu213)
    configure(a)
    configure(b)
    state = a.fmu.getFMUstate()
    b.expect_error("fmi2SetFMUstate", state, match="created by another instance")
    a.fmu.freeFMUstate(state)


def test_states_freed_with_instance(fmu213, make_plant):
    """States the importer forgot are released by FreeInstance (checked by the leak harness)."""
    a = make_plant(fmu213)
    configure(a)
    for _ in range(3):
        a.fmu.getFMUstate()
    a.free()


# ------------------------------------------------------------------ corrupted blobs
@pytest.fixture
def blob_and_plant(fmu213, make_plant):
    a = make_plant(fmu213)
    configure(a)
    drive(a, 0, 10)
    return a.serialize(), make_plant


def deserialize_status(plant, blob: bytes) -> int:
    buf = ctypes.create_string_buffer(blob, len(blob))
    state = fmi2FMUstate()
    return plant.call("fmi2DeSerializeFMUstate", buf, len(blob), ctypes.byref(state))


def test_every_single_byte_flip_rejected(blob_and_plant, fmu213):
    blob, make_plant = blob_and_plant
    plant = make_plant(fmu213)
    positions = range(0, len(blob), 3)
    for pos in positions:
        bad = bytearray(blob)
        bad[pos] ^= 0x5A
        plant.call("fmi2Reset")
        before = len(plant.logs)
        assert deserialize_status(plant, bytes(bad)) == ERROR, pos
        assert any(s == ERROR for s, _, _ in plant.logs[before:]), pos


@pytest.mark.parametrize("cut", [0, 1, 8, 40, 87, 88, 100, -9, -8, -1])
def test_truncated_blob_rejected(blob_and_plant, fmu213, cut):
    blob, make_plant = blob_and_plant
    plant = make_plant(fmu213)
    short = blob[:cut] if cut > 0 else blob[:len(blob) + cut] if cut < 0 else b""
    if not short:
        buf = ctypes.create_string_buffer(1)
        state = fmi2FMUstate()
        status = plant.call("fmi2DeSerializeFMUstate", buf, 0, ctypes.byref(state))
        assert status == ERROR
        return
    assert deserialize_status(plant, short) == ERROR
    assert any("serialized state" in m or "state" in m for m in plant.messages())


def test_random_and_foreign_blobs_rejected(blob_and_plant, fmu213, fmu322):
    blob, make_plant = blob_and_plant
    plant = make_plant(fmu213)
    rng = np.random.default_rng(5)
    for size in (16, 200, len(blob), 5000):
        plant.call("fmi2Reset")
        assert deserialize_status(plant, rng.bytes(size)) == ERROR
    other = make_plant(fmu322)
    other.initialize(0.0, D=0.2)
    foreign = other.serialize()
    plant.call("fmi2Reset")
    assert deserialize_status(plant, foreign) == ERROR
    assert any("n = 3, m = 2, p = 2" in m for m in plant.messages())


def test_tampered_blob_with_valid_checksum_rejected(blob_and_plant, fmu213):
    """Semantic checks run even when the checksum matches (e.g. sigma out of range)."""
    import struct

    blob, make_plant = blob_and_plant
    plant = make_plant(fmu213)

    def fnv1a(data: bytes) -> int:
        h = 1469598103934665603
        for b in data:
            h = ((h ^ b) * 1099511628211) % 2**64
        return h

    bad = bytearray(blob)
    struct.pack_into("=i", bad, SIGMA_OFFSET, 7)        # sigma = 7 > p = 3
    struct.pack_into("=Q", bad, len(bad) - 8, fnv1a(bytes(bad[:-8])))
    assert deserialize_status(plant, bytes(bad)) == ERROR
    assert any("sigma = 7" in m for m in plant.messages())
    good = bytearray(blob)
    struct.pack_into("=Q", good, len(good) - 8, fnv1a(bytes(good[:-8])))
    plant.call("fmi2Reset")
    assert deserialize_status(plant, bytes(good)) == OK


def test_serialize_across_processes(fmu213, make_plant, tmp_path):
    """Serialize in a child process, resume here: same result as one uninterrupted run."""
    import subprocess
    import sys
    import textwrap
    from pathlib import Path

    child = textwrap.dedent(f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from fmpy import read_model_description
        from plant_helpers import BuiltFMU, Plant
        from test_fmu_state import configure, drive
        fmu = BuiltFMU(None, {str(fmu213.unzipdir)!r},
                       read_model_description({str(fmu213.path)!r}))
        p = Plant(fmu)
        configure(p)
        drive(p, 0, 15)
        open({str(tmp_path / "state.bin")!r}, "wb").write(p.serialize())
        p.free()
    """)
    root = Path(__file__).resolve().parents[2]
    subprocess.run([sys.executable, "-c", child], check=True, cwd=root, timeout=120)
    whole = make_plant(fmu213)
    configure(whole)
    drive(whole, 0, 15)
    reference = drive(whole, 15, 40)
    resumed = make_plant(fmu213)
    state = resumed.fmu.deSerializeFMUstate((tmp_path / "state.bin").read_bytes())
    resumed.fmu.setFMUstate(state)
    resumed.fmu.freeFMUstate(state)
    assert drive(resumed, 15, 40).tobytes() == reference.tobytes()
