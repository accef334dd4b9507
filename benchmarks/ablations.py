"""Benchmark: the paper's ablations (Table 2, sequence length, backbones, ALS curve) on the synthetic rig.

Every variant is a set of recipe overrides of one model, trained with the same fixed budget through Lightning and
evaluated on the synthetic test split (overall / wrists / legs MPJPE and MPJVE, cm), beside the paper's numbers, with
a better / worse / within-noise verdict per row. The code lives in :mod:`epfv2_zoo.bench.study` (also
``epfv2 bench ablations``), so the installed command and this script agree. Runs are resumable.

Run: ``.venv/bin/python benchmarks/ablations.py [--quick] [--out runs/ablations] [--seeds 0 1 2] [--only full kpt_head]``.
"""

from __future__ import annotations

import argparse

from epfv2_zoo.commands.bench import add_benchmark_arguments, run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python benchmarks/ablations.py", description=__doc__.split("\n\n")[0])
    add_benchmark_arguments(parser, "ablations")
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
