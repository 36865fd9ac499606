"""The CPU a benchmark ran on, as the numba kernels see it.

The histogram kernel takes a different stage 2 with AVX-512 than without it (hardware
gathers; the scalar vote loop for one candidate), so its figures, and the targetless
trials' times, belong to the CPU's name and whether it has AVX-512.
"""

from __future__ import annotations


def cpu_description() -> str:
    """``'znver3, no AVX-512'``: LLVM's name of the host CPU and whether it has AVX-512F."""
    from llvmlite import binding

    features = binding.get_host_cpu_features().flatten().split(",")
    avx512 = "AVX-512" if "+avx512f" in features else "no AVX-512"
    return f"{binding.get_host_cpu_name()}, {avx512}"
