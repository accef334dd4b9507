"""``epfv2 bench BENCHMARK ...``: the zoo's benchmarks, one sub-choice each.

A benchmark is a module exposing ``HELP`` (one line), ``add_arguments(parser)`` (its own flags) and ``run(args) ->
int`` (the contract of the zoo commands; ``run_cli`` where ``run`` is its library function), registered in
:data:`BENCHMARKS`; adding one is one entry. ``GRAMMAR`` (flag -> help) names the flags it shares with every command
(``model``, ``image_size``, ``quiet``, ``device``): they are added here, spelt by :mod:`~epfv2_zoo.commands.flags`
and :mod:`~epfv2_zoo.commands.device`, because the bench layer imports no command; ``OLD_SPELLINGS`` (old flag ->
(``GRAMMAR`` key, old value -> new value)) keeps a benchmark's own old flag for a shared one working, with a notice.
Every benchmark takes ``--quiet`` (its progress goes to stderr); one that runs a torch network takes ``--device`` or
says in its help why it measures the CPU only.
``ablations``: the paper's ablation study on the synthetic rig (:mod:`epfv2_zoo.bench.study`);
``latency``: per-frame streaming latency beside the paper's table (:mod:`epfv2_zoo.bench.latency`);
``quantization``: int8 against float32 onnxruntime (:mod:`epfv2_zoo.bench.quantization`);
``decoder-step``: the streaming decoder + heads KV step under torch.profiler (:mod:`epfv2_zoo.bench.decoder_step`);
``batched-streams``: that step per stream when B streams share a batch (:mod:`epfv2_zoo.bench.batched_streams`);
``loader-throughput``: views/s of the raw EgoBody3M reader and of shards (:mod:`epfv2_zoo.bench.loader_throughput`);
``compiled-tracker``: a whole streamed frame, eager against compiled (:mod:`epfv2_zoo.bench.compiled_tracker`).
"""

from __future__ import annotations

import argparse
import importlib

from epfv2_zoo.commands.device import add_device, resolve_device
from epfv2_zoo.commands.flags import add_deprecated, add_image_size, add_model, add_quiet

#: Benchmark name -> module (``HELP``, ``add_arguments``, ``run``, optional ``GRAMMAR``).
BENCHMARKS: dict[str, str] = {
    "latency": "epfv2_zoo.bench.latency",
    "ablations": "epfv2_zoo.bench.study.cli",
    "quantization": "epfv2_zoo.bench.quantization",
    "decoder-step": "epfv2_zoo.bench.decoder_step",
    "batched-streams": "epfv2_zoo.bench.batched_streams",
    "loader-throughput": "epfv2_zoo.bench.loader_throughput",
    "compiled-tracker": "epfv2_zoo.bench.compiled_tracker",
}

#: Benchmarks that took ``--height`` / ``--width`` before ``--image-size``: the old flags stay for one release.
OLD_HEIGHT_WIDTH = {"latency"}


def add_benchmark_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    """Every flag of benchmark ``name`` on ``parser``, its shared ones in the zoo's spelling, and its runner."""
    module = importlib.import_module(BENCHMARKS[name])
    grammar = getattr(module, "GRAMMAR", {})
    if "model" in grammar:
        add_model(parser, grammar["model"])
    if "image_size" in grammar:
        add_image_size(parser, grammar["image_size"], old_height_width=name in OLD_HEIGHT_WIDTH)
    if "quiet" in grammar:
        add_quiet(parser, grammar["quiet"])
    if "device" in grammar:
        add_device(parser, grammar["device"])
    for old, (key, values) in getattr(module, "OLD_SPELLINGS", {}).items():
        add_deprecated(parser, old, "--" + key.replace("_", "-"), dest=key, type=lambda v, values=values: values.get(v, v))
    module.add_arguments(parser)
    parser.set_defaults(_bench_run=getattr(module, "run_cli", module.run), _bench_prog=parser.prog)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="benchmark", metavar="BENCHMARK", required=True)
    for name, module_name in BENCHMARKS.items():
        help = importlib.import_module(module_name).HELP
        add_benchmark_arguments(sub.add_parser(name, help=help, description=help), name)


def run(args: argparse.Namespace) -> int:
    if "device" in vars(args):  # a device this machine lacks is one line, before any weights are read
        args.device = resolve_device(args.device)
    return int(args._bench_run(args) or 0)
