"""The CPU kernels of numpy's OpenBLAS, numpy itself and torch, pinned to the AVX2 level.

Each of these libraries picks its kernels by the CPU it loads on, and kernels of different
widths add in different orders, so the last bits of a result follow the machine. Measured on
an AMD EPYC with AVX2 and no AVX-512: the quick profile's data set is ``b63a5e6a...`` with
OpenBLAS' Haswell kernels (its own choice there) and ``ba80d140...`` with its Sandybridge or
Prescott ones (``OPENBLAS_CORETYPE``); switching numpy's own AVX2 loops off leaves it
unchanged. A machine with AVX-512 gets wider kernels again from OpenBLAS, numpy (its float64
AVX-512 loops) and torch. So on any CPU with AVX2 and FMA (x86-64-v3) every process of the
package asks each library for its AVX2 kernels, the widest all such machines share; a variable
the environment already sets is left as it is. On another CPU nothing is pinned, and its
outputs may differ from the committed locks in the last bits (docs/results.md,
"Reproducibility across machines").

torch's MKL is not pinned: ``MKL_CBWR=AVX2`` changes the NN model's bytes on this AMD machine
(MKL's own choice on it is another path than its AVX2 one), so the pin would change the
committed outputs; a machine where MKL picks yet another path (an Intel one with AVX-512) may
train other NN bytes.

The libraries read these variables once, when they load: :func:`pin_cpu_kernels` runs when the
package is imported (``stackguide/__init__.py``), before any of its modules imports numpy or
torch; in a process that loaded them first, it changes nothing there, only in the processes
that process starts.
"""

from __future__ import annotations

import os
import platform
from collections.abc import MutableMapping
from pathlib import Path

PINS = {
    "OPENBLAS_CORETYPE": "Haswell",  # numpy's OpenBLAS (DYNAMIC_ARCH): its AVX2 kernels
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",  # numpy's AVX-512 loops off
    "ATEN_CPU_CAPABILITY": "avx2",  # torch's own kernels
}


def has_avx2_and_fma(cpuinfo: str | Path = "/proc/cpuinfo") -> bool:
    """Whether the CPU's flags (the first ``flags`` line of ``cpuinfo``) include avx2 and fma."""
    try:
        lines = Path(cpuinfo).read_text().splitlines()
    except OSError:
        return False
    flags = next((line.split(":", 1)[1].split() for line in lines
                  if line.startswith("flags") and ":" in line), [])
    return {"avx2", "fma"} <= set(flags)


def pin_cpu_kernels(environ: MutableMapping[str, str] = os.environ,
                    cpuinfo: str | Path = "/proc/cpuinfo",
                    machine: str | None = None) -> dict[str, str]:
    """Set in ``environ`` each pin of :data:`PINS` it does not set already, on an x86-64 CPU
    with AVX2 and FMA; returns the variables set (none on another CPU)."""
    if (machine or platform.machine()).lower() not in ("x86_64", "amd64"):
        return {}
    if not has_avx2_and_fma(cpuinfo):
        return {}
    chosen = {key: value for key, value in PINS.items() if key not in environ}
    environ.update(chosen)
    return chosen
