"""Serialized controller states: bit-for-bit round trips, continuation, damaged blobs refused.

A state taken mid-run (inside a dwell window, with a pending input and, for the exact
predictor, a horizon spanning switches) and restored into a fresh controller with the
same parameters must continue exactly like the original: the same u and P bit for bit.
Any damaged, truncated or foreign blob is refused with a message, and the controller
it was offered to is unchanged.
"""

from __future__ import annotations

import numpy as np
import pytest
from core_support import twin
from support.systems import paper_system, random_system

from swdelay.errors import ConfigurationError

CASES = [("U1", True, "exact", "own"), ("U1", False, "compat", "published"),
         ("U2", True, "compat", "own"), ("U2", False, "exact", "published"),
         ("exact", True, "exact", "own"), ("exact", True, "compat", "published"),
         ("single-mode", True, "exact", "own"), ("state-feedback", True, "exact", "own")]


def _states(n, steps, seed):
    return np.random.default_rng(seed).normal(size=(steps, n))


@pytest.mark.parametrize("direct_max", [0, -1], ids=["direct", "running"])
@pytest.mark.parametrize("system_name", ["paper", "random"])
@pytest.mark.parametrize("kind,dwell,disc,history", CASES)
def test_round_trip_and_continuation(system_name, kind, dwell, disc, history, direct_max):
    """Running sums (Horner states, interior-segment cache) travel with the state."""
    system = paper_system() if system_name == "paper" else random_system()
    py = system.python(kind, use_dwell_time=dwell, discretization=disc, history=history)
    a, b = twin(py, direct_max=direct_max), twin(py, direct_max=direct_max)
    N = round(system.D / system.h)
    steps = N + N // 2 + 3
    sigmas = system.signal.modes_on_grid(system.h, 3 * N)
    xs = _states(system.A.shape[1], 3 * N, 4)
    t0 = 2 * system.h
    a.reset(t0, x0=system.x0, u_history=system.u_history)
    for k in range(steps):
        a(t0 + k * system.h, xs[k], int(sigmas[k + 2]))
    blob = a.get_state()
    assert isinstance(blob, bytes) and blob[:8] == b"SWDCTRL\0"
    b.set_state(blob)
    assert b.get_state() == blob                        # bit for bit
    assert np.array_equal(b.prediction, a.prediction)
    assert b.tau == a.tau
    for k in range(steps, 3 * N - 2):
        t = t0 + k * system.h
        ua, ub = a(t, xs[k], int(sigmas[k + 2])), b(t, xs[k], int(sigmas[k + 2]))
        assert np.array_equal(ua, ub), k
        assert np.array_equal(a.prediction, b.prediction), k
        assert a.tau == b.tau
    assert a.get_state() == b.get_state()


def _blob_and_controller():
    """U2 of the paper with u's input sum in running tails (``conv_block=-1``; the cost
    model takes the FFT form there), so that the blob holds moving sums."""
    system = paper_system()
    c = twin(system.python("U2"), conv_block=-1)
    for k in range(1500):
        c(k * system.h, np.array([np.sin(k), 1.0]), 1 + (k // 400) % 3)
    return system, c, c.get_state()


def _fnv1a(data):
    """The blob's checksum (FNV-1a, 64 bit)."""
    h = 1469598103934665603
    for byte in data:
        h = ((h ^ byte) * 1099511628211) % 2**64
    return h


def _patched(blob, offset, data):
    out = bytearray(blob)
    out[offset:offset + len(data)] = data
    return bytes(out)


def test_damaged_blobs_are_refused_and_change_nothing():
    system, c, blob = _blob_and_controller()
    other = twin(system.python("U2"), conv_block=-1)
    before = other.get_state()
    flipped = bytearray(blob)
    flipped[len(blob) // 2] ^= 0x10
    cases = [
        (bytes(flipped), r"state checksum mismatch"),
        (blob[:-1], r"state declares \d+ bytes, \d+ were given"),
        (blob + b"\0", r"state declares \d+ bytes, \d+ were given"),
        (blob[:20], r"state blob of 20 bytes is too short"),
        (b"X" + blob[1:], r"not a swdelay controller state \(bad magic\)"),
        (_patched(blob, 8, (7).to_bytes(4, "little")), r"state format version 7, expected 1"),
        (_patched(blob, 12, (0x04030201).to_bytes(4, "little")), r"another byte order"),
        (_patched(blob, 20, (3).to_bytes(4, "little")), r"state has kind 2, n = 3"),
    ]
    for data, match in cases:
        with pytest.raises(ConfigurationError, match=match):
            other.set_state(data)
        assert other.get_state() == before
    with pytest.raises(ConfigurationError, match=r"state: expected bytes, got str"):
        other.set_state("not bytes")


def test_state_of_other_parameters_is_refused():
    system, c, blob = _blob_and_controller()
    no_dwell = twin(system.python("U2", use_dwell_time=False))
    with pytest.raises(ConfigurationError, match=r"other parameters \(digest\)"):
        no_dwell.set_state(blob)
    shorter = twin(system.python("U2", delay=0.9))
    with pytest.raises(ConfigurationError, match=r"other parameters|state declares"):
        shorter.set_state(blob)


def test_values_inside_a_valid_checksum_are_still_checked():
    """A blob re-checksummed after tampering (NaN in the history) is refused anyway."""
    import struct

    system, c, blob = _blob_and_controller()

    header, t0 = 64, 8
    k_offset = header + t0
    # payload: t0, k, k0 (8 bytes each), s0, sigma_prev (4 each), n_tau (8), u_history (m = 1)
    ring = header + 8 + 8 + 8 + 4 + 4 + 8 + 8       # first double of the input ring buffer
    for offset, data, match in [
        (ring, struct.pack("<d", float("nan")), r"non-finite values"),
        (k_offset, struct.pack("<q", -5), r"inconsistent step counters"),
    ]:
        body = bytearray(blob[:-8])
        body[offset:offset + len(data)] = data
        forged = bytes(body) + struct.pack("<Q", _fnv1a(body))
        with pytest.raises(ConfigurationError, match=match):
            c.set_state(forged)


def test_a_running_sum_reaching_outside_its_table_is_refused():
    """A re-checksummed blob whose running sum would read outside its coefficient table at
    the next step (a window longer than the table, or a sum moved on at a step not yet
    taken) is refused; before the check the first of these crashed the process."""
    import struct

    system, c, blob = _blob_and_controller()
    p, n = 3, 2
    # the blob ends: running sums (U2: q = p tails, then p (7) sums), tails_k, tails_v,
    # int_count, checksum; a sum is valid (4), k, ja, jf, age (8 each), H (8 n)
    size = 4 + 32 + 8 * n
    first = len(blob) - 8 - 8 - 8 * p * n - 8 - 2 * p * size
    valid, k, ja, jf, age = struct.unpack_from("<i4q", blob, first)
    assert valid == 1 and 0 < jf - ja + 1 < 1001 and k == 1499    # the first tail

    def forged(**fields):
        body = bytearray(blob[:-8])
        values = {"k": k, "ja": ja, "jf": jf, "age": age, **fields}
        struct.pack_into("<i4q", body, first, 1, values["k"], values["ja"], values["jf"],
                         values["age"])
        return bytes(body) + struct.pack("<Q", _fnv1a(body))

    fresh = twin(system.python("U2"), conv_block=-1)
    fresh.set_state(forged())           # the offsets are right: the unchanged sum is taken
    for bad in ({"ja": jf - 10**8}, {"ja": jf - 1000}, {"k": 1500}, {"jf": k + 1}):
        with pytest.raises(ConfigurationError, match="inconsistent running sum"):
            fresh.set_state(forged(**bad))


def test_exact_predictor_interior_cache_travels_with_the_state():
    """Switches every 0.2 s put interior segments in the 1 s horizon; the blob carries them."""
    from orchestrator import SwitchingSignal

    system = paper_system()
    signal = SwitchingSignal(np.arange(0.0, 12.0, 0.2), [1 + i % 3 for i in range(60)])
    py = predictors_exact(system, signal)
    a, b = twin(py, direct_max=-1), twin(py, direct_max=-1)
    fresh_size = len(a.get_state())
    sigmas = signal.modes_on_grid(system.h, 3000)
    xs = _states(2, 3000, 8)
    for k in range(1234):
        a(k * system.h, xs[k], int(sigmas[k]))
    blob = a.get_state()
    assert len(blob) > fresh_size          # the interior-segment cache is in the blob
    b.set_state(blob)
    assert b.get_state() == blob
    for k in range(1234, 2500):
        assert np.array_equal(a(k * system.h, xs[k], int(sigmas[k])),
                              b(k * system.h, xs[k], int(sigmas[k])))


def predictors_exact(system, signal):
    from controllers.exact import ExactPredictor

    return ExactPredictor(system.A, system.B, system.K, delay=system.D, h=system.h,
                                     signal=signal)


def test_random_damage_is_always_detected():
    """300 random corruptions (flipped bytes, truncations, splices): every one refused."""
    system, c, blob = _blob_and_controller()
    target = twin(system.python("U2"), conv_block=-1)
    before = target.get_state()
    rng = np.random.default_rng(17)
    for trial in range(300):
        data = bytearray(blob)
        kind = trial % 3
        if kind == 0:
            for _ in range(int(rng.integers(1, 4))):
                data[int(rng.integers(len(data)))] ^= int(rng.integers(1, 256))
        elif kind == 1:
            data = data[:int(rng.integers(len(data)))]
        else:
            at = int(rng.integers(len(data)))
            data = data[:at] + bytes(rng.integers(0, 256, int(rng.integers(1, 64)),
                                                  dtype=np.uint8)) + data[at:]
        with pytest.raises(ConfigurationError, match=r"state"):
            target.set_state(bytes(data))
    assert target.get_state() == before
