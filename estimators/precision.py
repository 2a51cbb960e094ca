"""The arithmetic the neural estimators train in: float32, or bfloat16 mixed precision where it is native.

``bfloat16`` runs the training forward pass under ``torch.autocast``: the matrix products (the
recurrent layers' included) take bfloat16 inputs and accumulate in float32, while the weights, the
optimiser's state, the loss and its reduction stay float32. Validation, ``predict`` and streaming
compute in float32 whatever the training precision, so a model's outputs do not depend on it, only
its weights do. ``auto`` takes bfloat16 only where the hardware multiplies in it natively: a CPU
with AVX-512 BF16 or AMX whose kernels torch runs at AVX-512 (not when the AVX2 kernels are pinned,
as ``bench regress`` pins them), or a CUDA GPU that computes it natively (Ampere and later);
float32 everywhere else, where bfloat16 would be emulated and slower. Asked for by name where it
is not native, ``bfloat16`` is refused (``ValueError``, before any work when the harness validates
the parameters): emulated it is slower, and oneDNN has no LSTM kernel for it there.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from pathlib import Path

import torch

PRECISIONS = ("auto", "float32", "bfloat16")
#: CPU flags (Linux's names) that mean bfloat16 products are native.
BF16_FLAGS = frozenset({"avx512_bf16", "amx_bf16"})


@functools.cache
def _cpu_flags() -> frozenset[str]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith("flags"):
            return frozenset(line.partition(":")[2].split())
    return frozenset()


def native_bfloat16(device: torch.device) -> bool:
    """Whether ``device`` multiplies bfloat16 natively (see the module's docstring)."""
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported(including_emulation=False))
    capability = torch.backends.cpu.get_cpu_capability()
    return capability not in ("DEFAULT", "NO AVX", "AVX2") and bool(_cpu_flags() & BF16_FLAGS)


def resolve_precision(precision: str, device: torch.device) -> str:
    """``auto`` -> ``bfloat16`` where native on ``device``, else ``float32``; the others as given."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; known: {', '.join(PRECISIONS)}")
    if precision == "auto":
        return "bfloat16" if native_bfloat16(device) else "float32"
    if precision == "bfloat16" and not native_bfloat16(device):
        # Emulated, it is slower than float32, and oneDNN's LSTM has no bfloat16 kernel to fall back on.
        raise ValueError(f"precision=bfloat16: {_no_native(device)}; use precision=auto (float32 here) or float32")
    return precision


def _no_native(device: torch.device) -> str:
    if device.type == "cuda":
        return "this GPU has no native bfloat16 (Ampere or later has)"
    capability = torch.backends.cpu.get_cpu_capability()
    if _cpu_flags() & BF16_FLAGS and capability in ("DEFAULT", "NO AVX", "AVX2"):
        return f"torch's CPU kernels are held at {capability}, which multiply no bfloat16"
    return "this CPU has no native bfloat16 (AVX-512 BF16 or AMX)"


@contextlib.contextmanager
def training_precision(precision: str, device: torch.device) -> Iterator[None]:
    """The block's forward pass in ``precision`` (a resolved one: ``float32`` or ``bfloat16``)."""
    if precision == "bfloat16":
        with torch.autocast(device_type=device.type, dtype=torch.bfloat16):
            yield
    else:
        yield
