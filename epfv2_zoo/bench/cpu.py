"""The CPU a speed figure was measured on: the instruction-set features that decide int8 and bf16 speed, and the
kernels torch and onnxruntime report. Every speed benchmark prints this line beside its rows."""

from __future__ import annotations

import platform
from pathlib import Path

#: Features that change which kernels run: AMX and AVX512-BF16 (fast bf16), VNNI (fast int8 dot products), AVX2.
RELEVANT = ("amx_tile", "amx_bf16", "amx_int8", "avx512_bf16", "avx512_vnni", "avx_vnni", "avx512f", "avx2")


def cpu_flags() -> set[str]:
    """The CPU flags of ``/proc/cpuinfo`` (empty where it does not exist)."""
    path = Path("/proc/cpuinfo")
    if not path.is_file():
        return set()
    for line in path.read_text().splitlines():
        if line.startswith("flags"):
            return set(line.split(":", 1)[1].split())
    return set()


def cpu_model() -> str:
    path = Path("/proc/cpuinfo")
    if path.is_file():
        for line in path.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def describe() -> str:
    """One line: CPU model, the relevant features present and absent, torch's and onnxruntime's kernels."""
    flags = cpu_flags()
    present = [f for f in RELEVANT if f in flags]
    absent = [f for f in RELEVANT if f not in flags]
    kernels = []
    try:
        import torch

        kernels.append(f"torch {torch.__version__} CPU capability {torch.backends.cpu.get_cpu_capability()}, "
                       f"oneDNN {'on' if torch.backends.mkldnn.is_available() else 'off'}")
    except ImportError:  # pragma: no cover - the torch-free runtime
        pass
    try:
        import onnxruntime as ort

        kernels.append(f"onnxruntime {ort.__version__} {', '.join(ort.get_available_providers())}")
    except ImportError:  # pragma: no cover
        pass
    return (f"CPU: {cpu_model()}; has {' '.join(present) or 'none of ' + '/'.join(RELEVANT)}; lacks "
            f"{' '.join(absent) or '-'}; " + "; ".join(kernels))


#: Short names of the features a row's speed depends on, in the order :func:`features` prints them.
FEATURE_LABELS = (("AMX", ("amx_tile", "amx_bf16", "amx_int8")), ("AVX512-BF16", ("avx512_bf16",)),
                  ("VNNI", ("avx512_vnni", "avx_vnni")), ("AVX-512", ("avx512f",)), ("AVX2", ("avx2",)))


def features() -> str:
    """A short column for every table row: e.g. ``"AVX2; no AMX/AVX512-BF16/VNNI/AVX-512"``."""
    flags = cpu_flags()
    has = [label for label, names in FEATURE_LABELS if any(n in flags for n in names)]
    lacks = [label for label, names in FEATURE_LABELS if not any(n in flags for n in names)]
    return "; ".join(([" ".join(has)] if has else []) + ([f"no {'/'.join(lacks)}"] if lacks else []))
