"""FMU identity: two independent builds of the plant FMU have one identity and the same
binary, whatever the zip bytes; the run id never depends on the .fmu file."""

import json
import subprocess
import sys
import zipfile

import pytest
from dask_cluster import ROOT, worker_env

BUILD = """
import json, sys
from fmus.build import build_plant_fmu
from orchestrator.batch.identity import fmu_identity
from orchestrator.store import sha256_file
path = build_plant_fmu(2, 1, 3)
print(json.dumps({"path": str(path), "identity": fmu_identity((2, 1, 3)),
                  "zip_sha256": sha256_file(path)}))
"""


@pytest.mark.slow
def test_two_builds_in_separate_caches_have_one_identity_and_one_binary(tmp_path):
    builds = []
    for i in range(2):
        home, cache = tmp_path / f"home{i}", tmp_path / f"cache{i}"
        home.mkdir()
        proc = subprocess.run([sys.executable, "-c", BUILD], cwd=ROOT,
                              env=worker_env(home, cache), capture_output=True, text=True,
                              timeout=300, check=True)
        builds.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    a, b = builds
    assert a["path"] != b["path"]                       # really two builds
    assert a["identity"] == b["identity"] and len(a["identity"]) == 64

    def binary(path):
        with zipfile.ZipFile(path) as zf:
            (so,) = [n for n in zf.namelist() if n.endswith(".so")]
            return zf.read(so)

    assert binary(a["path"]) == binary(b["path"])      # the same compiled plant


def test_fmu_identity_depends_on_dimensions_not_on_files():
    from orchestrator.batch.identity import fmu_identity

    assert fmu_identity((2, 1, 3)) == fmu_identity((2, 1, 3))
    assert fmu_identity((2, 1, 3)) != fmu_identity((2, 1, 2))
    assert fmu_identity((2, 1, 3)) != fmu_identity((3, 1, 3))
