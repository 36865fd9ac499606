"""The CPU a benchmark ran on, as the numba kernels see it.

The histogram kernel takes a different stage 2 with AVX-512 than without it (hardware
gathers; the scalar vote loop for one candidate), so its figures, and the targetless
trials' times, belong to the CPU's name and whether the kernels use AVX-512
(:func:`~camlidar.costs.projection_kernel.kernels_use_avx512`).
"""

from __future__ import annotations

from camlidar.costs.projection_kernel import kernels_use_avx512


def cpu_description() -> str:
    """``'znver3, no AVX-512'``: LLVM's name of the host CPU and whether the kernels use
    AVX-512."""
    from llvmlite import binding

    avx512 = "AVX-512" if kernels_use_avx512() else "no AVX-512"
    return f"{binding.get_host_cpu_name()}, {avx512}"
