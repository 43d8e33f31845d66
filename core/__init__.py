"""sojourn's framework: messages, the bus, plugins, launch files, recordings (nothing of rovers)."""

from sojourn.core import simd as _simd

# Before anything imports numpy or OpenCV: their kernels pinned, so runs agree across machines.
_simd.pin()
