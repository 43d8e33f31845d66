"""The same numbers on every x86-64 machine: numpy's and OpenCV's SIMD kernels pinned to a baseline.

Both libraries pick kernels by the CPU when they are imported (numpy: x86-64-v2, -v3 = AVX2/FMA,
-v4 = AVX-512; OpenCV: SSE3 up to AVX-512). The kernels round differently in the last bits —
numpy's float32 ``exp``, ``sin``, ``cos``, ``tanh`` differ between its v2 and v3 kernels here, and
its float64 ones on AVX-512 machines; OpenCV's ``solvePnPRansac`` returns another last bit with
AVX2 than without — and a SLAM or a visual odometry turns last bits into centimetres over a run
(docs/results.md, "The same figures on every machine"). So sojourn asks both for the kernels every
machine that runs them has: numpy's baseline (x86-64-v2, which this numpy requires anyway) and
OpenCV's SSE4.2 level. Measured here, neither the SLAM nor the visual odometry got slower.

:func:`pin` runs when ``sojourn.core`` is imported, before numpy or OpenCV are (the variables are
read at their import), and leaves alone any choice already in the environment; plugin processes
inherit it. ``SOJOURN_NATIVE_SIMD=1`` keeps the native kernels (faster on some machines, other
last bits). Other architectures keep theirs: only x86-64's kernels are pinned.
"""

from __future__ import annotations

import os
import platform
import sys

NATIVE = "SOJOURN_NATIVE_SIMD"
NUMPY = "NPY_DISABLE_CPU_FEATURES"
OPENCV = "OPENCV_CPU_DISABLE"

# numpy's dispatch targets above its x86 baseline: the names of numpy ≥ 2.4 and of earlier ones.
# numpy ignores names it does not know and features the CPU lacks.
NUMPY_X86 = ("X86_V3 X86_V4 AVX512_ICL AVX512_SPR "
             "AVX AVX2 FMA3 F16C AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL")

# OpenCV's names for what it dispatches above SSE4.2, each with the /proc/cpuinfo flags it needs:
# OpenCV warns about a name the CPU lacks, so only those present are listed.
OPENCV_X86 = {
    "AVX": ("avx",), "FP16": ("f16c",), "FMA3": ("fma",), "AVX2": ("avx2",), "AVX_VNNI": ("avx_vnni",),
    "AVX512F": ("avx512f",),
    "AVX512-SKX": ("avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"),
    "AVX512-CLX": ("avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl", "avx512_vnni"),
    "AVX512-ICL": ("avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl", "avx512_vnni", "avx512ifma",
                   "avx512vbmi", "avx512_vbmi2", "avx512_bitalg", "avx512_vpopcntdq"),
}


def cpu_flags(cpuinfo: str = "/proc/cpuinfo") -> set[str]:
    try:
        with open(cpuinfo) as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.partition(":")[2].split())
    except OSError:
        pass
    return set()


def portable_env(flags: set[str] | None = None) -> dict[str, str]:
    """The variables that pin both libraries on this machine (empty off x86-64)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return {}
    flags = cpu_flags() if flags is None else flags
    opencv = [name for name, need in OPENCV_X86.items() if all(f in flags for f in need)]
    return {NUMPY: NUMPY_X86, **({OPENCV: ",".join(opencv)} if opencv else {})}


def pin() -> dict[str, str]:
    """Set the variables not already set (none with SOJOURN_NATIVE_SIMD=1); what it set.

    Too late for a library already imported by then: it keeps the kernels it chose."""
    if os.environ.get(NATIVE, "") not in ("", "0"):
        return {}
    chosen = {}
    for key, value in portable_env().items():
        if key not in os.environ:
            os.environ[key] = chosen[key] = value
    return chosen


def numpy_dispatch() -> list[str]:
    """The SIMD targets above its baseline that numpy runs in this process (it reads the variable
    once, at import): empty when pinned."""
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy < 2
        from numpy.core import _multiarray_umath as umath
    return [t for t in umath.__cpu_dispatch__ if umath.__cpu_features__.get(t)]


def too_late() -> list[str]:
    """The libraries imported before :func:`pin` could reach them."""
    return [m for m in ("numpy", "cv2") if m in sys.modules]
