"""Fusion gives the same floats under every BLAS kernel and SIMD dispatch this machine can select.

Each case runs the five Walker Ranch rescuers and one synthetic rescuer in a subprocess whose
environment makes OpenBLAS pick another kernel (``OPENBLAS_CORETYPE``), numpy drop its AVX2/FMA
and AVX-512 loops (``NPY_DISABLE_CPU_FEATURES``) or glibc's libm take its variants without FMA and
AVX2 (``GLIBC_TUNABLES``), and compares the hash of every result with this process's. Before
fusion.fixed_order the first three OpenBLAS kernels gave three different hashes.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from _portable_probe import control_hash, fusion_hash

ROOT = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).with_name("_portable_probe.py")

ENVIRONMENTS: dict[str, dict[str, str]] = {
    "unset": {},
    "openblas-prescott": {"OPENBLAS_CORETYPE": "Prescott"},
    "openblas-sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "openblas-haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    # numpy >= 2.3 names its dispatch targets by x86-64 level; "AVX2,FMA3,AVX512F" is refused there
    "numpy-baseline-simd": {"NPY_DISABLE_CPU_FEATURES": "X86_V3,X86_V4,AVX512_ICL,AVX512_SPR"},
    "glibc-no-fma-avx2": {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA"},
}
_KNOBS = ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES", "GLIBC_TUNABLES")
pytestmark = pytest.mark.xdist_group("portable")  # one worker: the last test reads the others' probes


def _probe(extra: dict[str, str]) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in _KNOBS}
    env.update(extra)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(PROBE.parent)])
    out = subprocess.run([sys.executable, str(PROBE)], env=env, cwd=ROOT, capture_output=True, text=True,
                         timeout=120, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def here() -> dict[str, str]:
    """This process's hashes (whatever its environment)."""
    return {"fusion": fusion_hash(), "control": control_hash()}


@pytest.fixture(scope="module")
def probes() -> dict[str, dict]:
    return {}


@pytest.mark.parametrize("name", list(ENVIRONMENTS))
def test_fusion_floats_do_not_depend_on_the_cpu_kernels(name, here, probes):
    got = _probe(ENVIRONMENTS[name])
    probes[name] = got
    assert got["fusion"] == here["fusion"], f"{name}: {got['blas']}"
    if name == "numpy-baseline-simd":
        assert got["numpy_dispatch"] is False  # the variable took effect


def test_the_environments_do_change_blas_results(probes):
    """The cases above prove something: numpy's own ``@`` (BLAS) differs between their kernels."""
    if not all(n in probes for n in ENVIRONMENTS):
        pytest.skip("runs after the environment cases (same module, same worker)")
    if not all(b.startswith("openblas") for p in probes.values() for b in p["blas"]):
        pytest.skip("numpy's BLAS is not OpenBLAS here")
    kernels = {p["blas"][0] for p in probes.values()}
    assert len(kernels) >= 2, kernels
    assert len({p["control"] for p in probes.values()}) >= 2
