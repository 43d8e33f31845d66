"""numpy's and OpenCV's kernels pinned, so that a run gives the same last bits on every x86-64 machine."""

import os
import platform
import subprocess
import sys

import pytest

from sojourn.core import simd

# What a process computes with both libraries: float32 transcendental functions (numpy's v2 and v3
# kernels round them differently) and a PnP, the visual odometry's step.
PROBE = r"""
import hashlib, json, sys
import sojourn.core
import numpy as np, cv2
from sojourn.core.simd import numpy_dispatch
rng = np.random.default_rng(5)
x = rng.uniform(-20, 20, 100_000).astype(np.float32)
h = hashlib.md5()
for f in (np.exp, np.sin, np.cos, np.tanh):
    h.update(f(x).tobytes())
pts = rng.uniform([-2, -1, 4], [2, 1, 12], (60, 3))
K = np.array([[300.0, 0, 212], [0, 300, 200], [0, 0, 1]])
px, _ = cv2.projectPoints(pts, np.array([0.01, -0.02, 0.005]), np.array([0.1, 0.0, 0.3]), K, None)
px = px.reshape(-1, 2) + rng.normal(0, 0.3, (60, 2))
ok, rvec, tvec, inliers = cv2.solvePnPRansac(pts, px, K, None, iterationsCount=100, reprojectionError=1.0)
h.update(rvec.tobytes() + tvec.tobytes())
print(json.dumps({"hash": h.hexdigest(), "numpy": numpy_dispatch(), "avx2": bool(cv2.checkHardwareSupport(11))}))
"""


def probe(**env) -> dict:
    base = {k: v for k, v in os.environ.items() if k not in (simd.NUMPY, simd.OPENCV, simd.NATIVE)}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**base, **env}, capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert "OPENCV: Trying to disable" not in out.stderr, out.stderr
    import json
    return json.loads(out.stdout)


x86 = platform.machine().lower() in ("x86_64", "amd64")


@pytest.mark.skipif(not x86, reason="only x86-64's kernels are pinned")
def test_a_pinned_process_computes_what_a_machine_without_avx_does():
    pinned = probe()
    assert pinned["numpy"] == [] and pinned["avx2"] is False
    # A machine with nothing above x86-64-v2 (SSE4.2), emulated: every dispatch above it off, as
    # written here rather than as simd.py says.
    flags = simd.cpu_flags()
    opencv = [name for name, flag in (("AVX", "avx"), ("FP16", "f16c"), ("FMA3", "fma"), ("AVX2", "avx2"))
              if flag in flags]
    opencv += [name for name, need in simd.OPENCV_X86.items() if "AVX512" in name and set(need) <= flags]
    older = probe(**{simd.NUMPY: "X86_V3 X86_V4 AVX512_ICL AVX512_SPR AVX2 FMA3 AVX512F AVX512_SKX",
                     **({simd.OPENCV: ",".join(opencv)} if opencv else {})})
    assert older["hash"] == pinned["hash"]
    native = probe(**{simd.NATIVE: "1"})
    if "avx2" in simd.cpu_flags():
        # Here the native kernels are others, and they round otherwise: what pinning is for.
        assert native["numpy"] and native["avx2"] is True
        assert native["hash"] != pinned["hash"]


def test_only_the_features_the_cpu_has_are_named_for_opencv(monkeypatch):
    monkeypatch.setattr(platform, "machine", lambda: "x86_64")
    env = simd.portable_env({"sse4_2", "avx", "f16c", "fma", "avx2"})
    assert env[simd.OPENCV] == "AVX,FP16,FMA3,AVX2" and "X86_V3" in env[simd.NUMPY]
    skx = {"avx", "avx2", "fma", "f16c", "avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}
    assert simd.portable_env(skx)[simd.OPENCV].split(",")[-2:] == ["AVX512F", "AVX512-SKX"]
    assert simd.OPENCV not in simd.portable_env({"sse4_2"})
    monkeypatch.setattr(platform, "machine", lambda: "aarch64")
    assert simd.portable_env({"avx2"}) == {}


def test_pin_leaves_a_users_choice_and_the_native_switch_alone(monkeypatch):
    monkeypatch.setattr(platform, "machine", lambda: "x86_64")
    monkeypatch.setattr(simd, "cpu_flags", lambda: {"avx", "avx2"})
    monkeypatch.setenv(simd.NUMPY, "X86_V4")
    monkeypatch.delenv(simd.OPENCV, raising=False)
    monkeypatch.delenv(simd.NATIVE, raising=False)
    assert simd.pin() == {simd.OPENCV: "AVX,AVX2"}
    assert os.environ[simd.NUMPY] == "X86_V4"
    monkeypatch.delenv(simd.OPENCV)
    monkeypatch.setenv(simd.NATIVE, "1")
    assert simd.pin() == {} and simd.OPENCV not in os.environ


def test_every_benchmark_pins_the_kernels_before_numpy_or_opencv_load():
    """A bench script that imports numpy before sojourn runs the native kernels in-process, and its
    figures then differ from machine to machine in their last bits (the office loop's seed 1 with
    `odometry_scale.memory=60`: 0.747 m against 0.037 pinned)."""
    import ast
    from pathlib import Path

    heavy = {"numpy", "cv2", "open3d", "scipy"}
    late = []
    for script in sorted((Path(__file__).resolve().parents[1] / "bench").glob("*.py")):
        for node in ast.parse(script.read_text()).body:       # the module's own, top-level imports
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            roots = {n.split(".")[0] for n in names}
            if "sojourn" in roots:
                break
            if roots & heavy:
                late.append(f"{script.name}: {', '.join(sorted(roots & heavy))}")
                break
    assert not late, late
