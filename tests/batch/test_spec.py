"""Run specs: canonical serialisation, the golden run_id, seeds, spec builders."""

import hashlib
import json

import numpy as np
import pytest

from orchestrator.batch import (
    RunSpec,
    canonical_json,
    montecarlo_specs,
    parse_grid_values,
    parse_literal,
    run_id_of,
    sweep_specs,
)
from swdelay.errors import ConfigurationError

SPEC = RunSpec("paper", {"plant.D": 1.05, "controller.type": "U2",
                         "controller.use_dwell_time": False}, seed=7, sample=3)
CODE = {"version": "0.1.0", "sha256": "c" * 64}
DIGESTS = {"scenario_sha256": "a" * 64, "fmu": "b" * 64, "code": CODE}
# Regression pin of the payload layout (format 2): the text is the oracle, written out by
# hand from the canonical-JSON rules; the digest is hashlib's sha256 of that text.
GOLDEN_TEXT = ('{"code":{"sha256":"' + "c" * 64 + '","version":"0.1.0"},"fmu":"' + "b" * 64
               + '","format":2,"overrides":{"controller.type":"U2",'
               '"controller.use_dwell_time":false,"plant.D":1.05},"sample":3,'
               '"scenario_sha256":"' + "a" * 64 + '","seed":7}')
GOLDEN_ID = "1d7504b3023121eb183d7be5b6346c2f4c56eb9c850395bfc9c6d22232bc7941"


def test_golden_canonical_text_and_digest():
    payload = SPEC.payload(**DIGESTS)
    assert canonical_json(payload) == GOLDEN_TEXT
    assert hashlib.sha256(GOLDEN_TEXT.encode()).hexdigest() == GOLDEN_ID
    assert run_id_of(payload) == GOLDEN_ID


def test_key_order_does_not_matter():
    other = RunSpec("paper", {"controller.use_dwell_time": False, "controller.type": "U2",
                              "plant.D": 1.05}, seed=7, sample=3)
    assert other == SPEC
    assert run_id_of(other.payload(**DIGESTS)) == GOLDEN_ID


@pytest.mark.parametrize("change", [
    {"overrides": {"plant.D": 1.0500000000000003, "controller.type": "U2",
                   "controller.use_dwell_time": False}},
    {"seed": 8}, {"sample": 4}, {"fmu": "c" * 64}, {"scenario": "c" * 64},
    {"code": {"version": "0.1.0", "sha256": "d" * 64}},
    {"code": {"version": "0.1.1", "sha256": "c" * 64}},
])
def test_any_change_gives_a_new_id(change):
    spec = RunSpec("paper", change.get("overrides", SPEC.overrides),
                   seed=change.get("seed", 7), sample=change.get("sample", 3))
    digests = {"scenario_sha256": change.get("scenario", "a" * 64),
               "fmu": change.get("fmu", "b" * 64), "code": change.get("code", CODE)}
    assert run_id_of(spec.payload(**digests)) != GOLDEN_ID


def test_canonical_json_exact_floats_ints_and_numpy():
    assert canonical_json({"x": 0.1 + 0.2}) == '{"x":0.30000000000000004}'
    assert canonical_json({"x": 1}) != canonical_json({"x": 1.0})
    assert canonical_json({"x": np.float64(0.25), "y": np.int64(3), "z": (1, 2)}) == \
        '{"x":0.25,"y":3,"z":[1,2]}'


@pytest.mark.parametrize("bad, match", [(float("nan"), "not finite"), (float("inf"), "finite"),
                                        (object(), "cannot be part")])
def test_canonical_json_refuses(bad, match):
    with pytest.raises(ConfigurationError, match=match):
        canonical_json({"x": bad})


def test_spec_validation():
    with pytest.raises(ConfigurationError, match="needs a seed"):
        RunSpec("paper", sample=1)
    with pytest.raises(ConfigurationError, match="duplicate keys"):
        RunSpec("paper", (("a", 1), ("a", 2)))


def test_sample_seed_is_the_spawned_child_for_any_batch_size():
    for k, n, m in ((0, 1, 5), (3, 4, 1000)):
        small = np.random.SeedSequence(11).spawn(n)[k]
        large = np.random.SeedSequence(11).spawn(m)[k]
        mine = RunSpec("paper", seed=11, sample=k).signal_seed()
        draws = [np.random.default_rng(s).random(4) for s in (small, large, mine)]
        assert np.array_equal(draws[0], draws[1]) and np.array_equal(draws[0], draws[2])


def test_montecarlo_specs_pair_controllers_on_one_signal():
    specs = montecarlo_specs("paper", 3, controllers=("U1", "U2", "exact"), seed=5,
                             no_dwell_too=True)
    assert len(specs) == 3 * 5
    first = [s for s in specs if s.sample == 0]
    assert {(s.override_dict["controller.type"], s.override_dict.get(
        "controller.use_dwell_time")) for s in first} == {
        ("U1", True), ("U1", False), ("U2", True), ("U2", False), ("exact", None)}
    assert len({s.pair_key("x") for s in first}) == 1
    assert first[0].pair_key("x") != specs[-1].pair_key("x")
    # run k of a batch of N is run k of a batch of M >= k
    assert montecarlo_specs("paper", 7, seed=5)[:6] == montecarlo_specs("paper", 2, seed=5)
    # the fast copies equal specs built (and validated) one by one, ids included
    built = [RunSpec("paper", s.overrides, 5, s.sample) for s in specs]
    assert specs == built and [hash(s) for s in specs] == [hash(s) for s in built]
    ids = {"scenario_sha256": "a" * 64, "fmu": "f" * 64, "code": {"sha256": "c", "version": "1"}}
    assert [s.run_id(**ids) for s in specs] == [run_id_of(s.payload(**ids)) for s in built]


def test_sweep_specs_and_grid_values():
    grid = {"plant.D": parse_grid_values("0.9:1.1:21"), "controller.type":
            parse_grid_values("U1,U2")}
    assert grid["plant.D"][4] == 0.94 and grid["plant.D"][-1] == 1.1
    specs = sweep_specs("paper", grid, overrides={"simulation.T": 2.0})
    assert len(specs) == 42
    assert specs[1].override_dict == {"plant.D": 0.9, "controller.type": "U2",
                                      "simulation.T": 2.0}
    with pytest.raises(ConfigurationError, match="count must be"):
        parse_grid_values("1:2:0")
    with pytest.raises(ConfigurationError, match="start:stop:count"):
        parse_grid_values("a:b:c")
    assert [parse_literal(v) for v in ("true", "3", "2.5", "U1")] == [True, 3, 2.5, "U1"]
    with pytest.raises(ConfigurationError, match="n: 0"):
        montecarlo_specs("paper", 0)


def test_unknown_controllers_are_refused_in_one_place():
    with pytest.raises(ConfigurationError, match=r"--controllers: unknown controller\(s\) "
                       r"'U9'; known: U1, U2, exact"):
        montecarlo_specs("paper", 2, controllers=("U1", "U9"))
    with pytest.raises(ConfigurationError, match="--grid controller.type: unknown.*'V'"):
        sweep_specs("paper", {"controller.type": ["U1", "V"]})
    with pytest.raises(ConfigurationError, match="--grid plant.D: no values"):
        sweep_specs("paper", {"plant.D": []})


@pytest.mark.parametrize("spec", [SPEC, RunSpec("paper"), RunSpec("x", {"a": [1, 2.5]}),
                                  RunSpec("p", {"plant.D": 1.0}, seed=0, sample=0),
                                  RunSpec("p", {"k": np.float64(0.1), "n": np.int64(2)})])
def test_fast_run_id_and_pair_key_equal_the_canonical_json_way(spec):
    assert spec.run_id(**DIGESTS) == run_id_of(spec.payload(**DIGESTS))
    rest = {k: v for k, v in spec.overrides if not k.startswith("controller.")}
    oracle = hashlib.sha256(canonical_json({"scenario_sha256": "s", "overrides": rest,
                                            "seed": spec.seed, "sample": spec.sample})
                            .encode()).hexdigest()[:16]
    assert spec.pair_key("s") == oracle


def test_canonical_json_fast_path_agrees_with_the_generic_one():
    from orchestrator.batch.spec import _canonical_value

    obj = {"b": [1, 2.0, True, None, "s"], "a": {"z": 0.1, "y": (3,)}}
    assert canonical_json(obj) == json.dumps(_canonical_value(obj), sort_keys=True,
                                             separators=(",", ":"))
