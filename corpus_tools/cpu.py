"""The same bits on any x86-64 CPU with AVX2: one OpenBLAS kernel set for every job.

Read :func:`pin_blas_kernels`. numpy's linear algebra (the batched 3x3 SVDs of the rigid
fit, the smoothing solves, the face PCA) runs in the OpenBLAS bundled with numpy, built
with ``DYNAMIC_ARCH``: at load it picks the kernels for the CPU (Haswell kernels on an
AVX2 machine, SkylakeX on an AVX-512 one, ...). The kernels differ in the order and
fusing (FMA) of their sums, so the products' last bits follow the CPU: run here under
``OPENBLAS_CORETYPE=SandyBridge`` or ``Nehalem``, every headpose file of a take, one of
its three markers files and two of its six face files changed, while the Haswell kernels
(this machine's default) and numpy's own SIMD dispatch (``NPY_DISABLE_CPU_FEATURES=
X86_V3``) changed nothing. Pinning the kernel set makes the record reproducible across
x86-64 CPUs with AVX2 and FMA; it does not cover other architectures (ARM) or another
OpenBLAS version (both pinned by ``constraints.txt`` through numpy's wheel).
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

CORETYPE = "Haswell"
"""The OpenBLAS kernel set every job uses (AVX2 + FMA, double precision throughout)."""


def _cpu_flags(cpuinfo: str) -> set[str]:
    for line in cpuinfo.splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def pin_blas_kernels(
    environ: MutableMapping[str, str] | None = None, cpuinfo: str | None = None
) -> str | None:
    """Set ``OPENBLAS_CORETYPE=Haswell`` for this process if the CPU can run it.

    Must run before numpy is first imported (OpenBLAS reads the variable when it is
    loaded); ``corpus_tools.cli`` calls it first thing. A value already set (by the
    user, the cluster or a test) is kept; on a CPU without AVX2 and FMA, or where
    ``/proc/cpuinfo`` cannot be read, nothing is set (those kernels would not run).
    Returns the value in force, or None.

    >>> env = {}
    >>> pin_blas_kernels(env, cpuinfo="flags : sse2 avx avx2 fma"), env
    ('Haswell', {'OPENBLAS_CORETYPE': 'Haswell'})
    >>> pin_blas_kernels({"OPENBLAS_CORETYPE": "Zen"}, cpuinfo="flags : avx2 fma")
    'Zen'
    >>> pin_blas_kernels({}, cpuinfo="flags : sse2 avx") is None
    True
    """
    env = os.environ if environ is None else environ
    if env.get("OPENBLAS_CORETYPE"):
        return env["OPENBLAS_CORETYPE"]
    if cpuinfo is None:
        try:
            with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
                cpuinfo = f.read(65536)
        except OSError:
            return None
    if not {"avx2", "fma"} <= _cpu_flags(cpuinfo):
        return None
    env["OPENBLAS_CORETYPE"] = CORETYPE
    return CORETYPE
