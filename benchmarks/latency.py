"""Benchmark: EPFv2 per-frame streaming latency on the CPU beside the paper's supplementary latency table.

Eager fp32, eager bf16 (CPU autocast) and onnxruntime (CPU) per frame with the KV cache, the decoder and heads
alone (KV step vs recomputing the 16-frame window), this machine's float32 GEMM peak and the model's achieved
fraction of it; 4 views of 256x320, ResNet-18 and MobileNetV4-S, random weights. The measuring code lives in
:mod:`epfv2_zoo.bench.latency` (also ``epfv2 bench latency``), so the installed command and this script agree.

Run: ``.venv/bin/python benchmarks/latency.py [--quick] [--repeats 10] [--threads N] [--out latency.json]``.
"""

from __future__ import annotations

import sys

from epfv2_zoo.bench.latency import main

if __name__ == "__main__":
    sys.exit(main())
