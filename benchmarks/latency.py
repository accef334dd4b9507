"""EPFv2 per-frame streaming latency on the CPU beside the paper's supplementary latency table: ``epfv2 bench
latency`` (:mod:`epfv2_zoo.bench.latency`), kept under its old path for the commands in the docs.

Run: ``.venv/bin/python benchmarks/latency.py [--quick] [--repeats 10] [--threads N] [--image-size 256 320]``.
"""

from __future__ import annotations

import argparse

from epfv2_zoo.commands.bench import add_benchmark_arguments, run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/latency.py", description=__doc__.split("\n\n")[0])
    add_benchmark_arguments(parser, "latency")
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
