"""One compute thread per library in a plugin process: a graph's parallelism is its processes.

open3d's ray casts (OpenMP), numpy's linear algebra (OpenBLAS) and OpenCV each start a thread per
core on their own. In a launched graph a dozen such processes share the machine, so those threads
buy no speed: they wait for the cores the other plugins hold, and OpenMP's idle workers spin
before they sleep. Measured on a 2-core machine (``bench/threads.py``): a stereo pair's rendering
took half the CPU on one thread per library and less wall time (208 → 129 ms beside the eyes' own
two threads); in the navigation demo's lockstep graph that camera's CPU had been a third of the
run's. So the launcher and the agent start every plugin with one thread per library, unless the
user's environment or the plugin's ``env:`` in the launch file says otherwise
(``env: {OMP_NUM_THREADS: "2"}`` gives one plugin two). Work split among threads over
independent items (rays, pixels) gives the same results on any count.
"""

from __future__ import annotations

import os

#: The variables each library reads at import for its thread count.
ONE_THREAD = {
    "OMP_NUM_THREADS": "1",          # OpenMP: open3d's ray casting and point-cloud kernels
    "OPENBLAS_NUM_THREADS": "1",     # numpy's and scipy's BLAS
    "MKL_NUM_THREADS": "1",          # the same where numpy is built on MKL
    "OPENCV_FOR_THREADS_NUM": "1",   # OpenCV's parallel_for_ (the visual odometry)
    "NUMBA_NUM_THREADS": "1",        # numba's parallel loops
}


def plugin_env(extra: dict[str, str] | None = None, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a plugin process: ``base`` (this process's) with ``extra`` (the launch
    file's ``env:``) over it, and one thread per library where neither names a count."""
    return {**ONE_THREAD, **(os.environ if base is None else base), **(extra or {})}
