"""Views/s delivered by the raw EgoBody3M folder reader and by litdata shards: ``epfv2 bench loader-throughput``
(:mod:`epfv2_zoo.bench.loader_throughput`), kept under its old path for the commands in the docs.

Run: ``.venv/bin/python benchmarks/loader_throughput.py [--workers 0 1 2] [--image-size 256 320] [--out page.md]``.
"""

from __future__ import annotations

import argparse

from epfv2_zoo.commands.bench import add_benchmark_arguments, run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/loader_throughput.py",
                                     description=__doc__.split("\n\n")[0])
    add_benchmark_arguments(parser, "loader-throughput")
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
