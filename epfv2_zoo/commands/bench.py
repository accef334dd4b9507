"""``epfv2 bench BENCHMARK ...``: the zoo's benchmarks, one sub-choice each.

A benchmark is a module exposing ``HELP`` (one line), ``add_arguments(parser)`` and ``run(args) -> int`` (the
contract of the zoo commands), registered in :data:`BENCHMARKS`; adding one is one entry.
``ablations``: the paper's ablation study on the synthetic rig (:mod:`epfv2_zoo.bench.study`);
``latency``: per-frame streaming latency beside the paper's table (:mod:`epfv2_zoo.bench.latency`);
``quantization``: int8 against float32 onnxruntime (:mod:`epfv2_zoo.bench.quantization`);
``decoder-step``: the streaming decoder + heads KV step under torch.profiler (:mod:`epfv2_zoo.bench.decoder_step`);
``batched-streams``: that step per stream when B streams share a batch (:mod:`epfv2_zoo.bench.batched_streams`).
"""

from __future__ import annotations

import argparse
import importlib


#: Benchmark name -> module (``HELP``, ``add_arguments``, ``run``).
BENCHMARKS: dict[str, str] = {
    "latency": "epfv2_zoo.bench.latency",
    "ablations": "epfv2_zoo.bench.study.cli",
    "quantization": "epfv2_zoo.bench.quantization",
    "decoder-step": "epfv2_zoo.bench.decoder_step",
    "batched-streams": "epfv2_zoo.bench.batched_streams",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="benchmark", metavar="BENCHMARK", required=True)
    for name, module_name in BENCHMARKS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_bench_run=getattr(module, "run_cli", module.run))


def run(args: argparse.Namespace) -> int:
    return int(args._bench_run(args) or 0)
