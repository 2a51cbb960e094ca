"""Processor-independent numerics for the runs whose bits are compared: pin torch's and numpy's kernels.

torch (ATen and oneDNN) and numpy pick SIMD kernels for the processor they run on. On a CPU with
AVX-512 they take other kernels than on one with AVX2 only, the kernels round differently, and a
trained network's metrics then differ in the fourth significant digit. Holding both to the AVX2
level makes an AVX-512 machine compute what an AVX2 machine computes. The pins are environment
variables that the libraries read once, when they load, so they are set in a fresh process
(``pinned_env``) and never in one that has already imported numpy or torch. What took effect is read
back in that process (``in_effect``) and recorded with the results.

Users' own runs keep native speed; only ``bench regress`` pins.
"""

from __future__ import annotations

import os
import platform

#: The environment variables ``pinned_env`` sets. numpy's BLAS (OpenBLAS) is not pinned: the machines
#: this runs on may set OPENBLAS_CORETYPE themselves, and the estimators that use it most (SVM, EKF)
#: measured no rounding noise at all.
PINS = ("ATEN_CPU_CAPABILITY", "ONEDNN_MAX_CPU_ISA", "MKL_CBWR", "NPY_DISABLE_CPU_FEATURES")
#: Processor feature names of numpy's AVX-512 kernels (numpy 2.x groups; 1.x used the AVX512* names).
_NUMPY_AVX512_PREFIXES = ("X86_V4", "AVX512")


def _numpy_cpu_tables():
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy 1.x
        from numpy.core import _multiarray_umath as umath
    return umath.__cpu_features__, umath.__cpu_dispatch__


def numpy_avx512_targets() -> list[str]:
    """The AVX-512 targets this numpy dispatches to on this CPU (the names ``NPY_DISABLE_CPU_FEATURES``
    takes). Only those the CPU has: naming one it lacks makes numpy warn at import."""
    features, dispatch = _numpy_cpu_tables()
    return [name for name in dispatch if name.startswith(_NUMPY_AVX512_PREFIXES) and features.get(name)]


def pinned_env(base: dict | None = None) -> dict[str, str]:
    """``base`` (default: this process's environment) with torch and numpy held to AVX2 kernels."""
    env = dict(os.environ if base is None else base)
    env["ATEN_CPU_CAPABILITY"] = "avx2"  # ATen's vectorised kernels (it takes the lower of this and the CPU's)
    env["ONEDNN_MAX_CPU_ISA"] = "AVX2"  # oneDNN, which runs torch's LSTM and matmul paths
    env["MKL_CBWR"] = "AVX2"  # MKL (torch's BLAS): its AVX2 path, with the same results on every AVX2 CPU
    # numpy's AVX-512 targets, and any the caller disabled already: a process started with them off
    # sees them as absent (``numpy_avx512_targets`` lists none), and the child must keep them off.
    disabled = [*env.get("NPY_DISABLE_CPU_FEATURES", "").split(), *numpy_avx512_targets()]
    env["NPY_DISABLE_CPU_FEATURES"] = " ".join(dict.fromkeys(disabled))  # empty: nothing to disable
    return env


def cpu_model() -> str:
    """The processor's model name (Linux), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def in_effect() -> dict:
    """The numerics this process computes with: CPU, numpy's and torch's versions and kernel levels.

    Imports numpy and torch: call it where both are about to be used anyway.
    """
    import numpy as np
    import torch

    features, dispatch = _numpy_cpu_tables()
    avx512 = [name for name in dispatch if name.startswith(_NUMPY_AVX512_PREFIXES)]
    return {
        "libraries": library_versions(),
        "cpu": cpu_model(),
        "cpu_has_avx512": bool(features.get("AVX512F")),
        "numpy": np.__version__,
        "numpy_avx512_kernels": any(features.get(name) for name in avx512),
        "torch": torch.__version__.split("+")[0],
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        "torch_threads": torch.get_num_threads(),
        "pins": {k: os.environ[k] for k in PINS if k in os.environ},
    }


def pinned_in_effect(numerics: dict) -> bool:
    """Whether a process that asked for the pins computed at the AVX2 level (torch and numpy)."""
    return not numerics["numpy_avx512_kernels"] and "512" not in str(numerics["torch_capability"])


#: The libraries whose kernels compute the regress suite's numbers.
LIBRARIES = ("numpy", "torch", "scipy", "scikit-learn", "numba", "pybullet", "filterpy")


def library_versions() -> dict[str, str]:
    """Installed versions of ``LIBRARIES`` (a newer release may round differently)."""
    from importlib import metadata

    versions = {}
    for name in LIBRARIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions
