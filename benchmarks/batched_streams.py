"""Benchmark: the streaming decoder + heads KV step per stream when B streams are stepped as one batch, eager and as
the decoder-mode export in onnxruntime, timed round-robin in one run (ratios to batch 1). The code lives in
:mod:`epfv2_zoo.bench.batched_streams`.

Run: ``.venv/bin/python benchmarks/batched_streams.py [--model epfv2-r18] [--batches 1 2 4 8 16] [--out b.json]``.
"""

from __future__ import annotations

import sys

from epfv2_zoo.bench.batched_streams import main

if __name__ == "__main__":
    sys.exit(main())
