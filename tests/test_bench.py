"""``epfv2 bench``: every benchmark module is a sub-choice, and the harnesses sit below the commands (no import of
``epfv2_zoo.commands`` or ``epfv2_zoo.cli`` from ``epfv2_zoo.bench``, lazy imports included)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from epfv2_zoo.cli import build_parser
from epfv2_zoo.commands.bench import BENCHMARKS

BENCH = Path(__file__).resolve().parents[1] / "epfv2_zoo" / "bench"


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_the_bench_layer_imports_no_command():
    upward = {f"{p.relative_to(BENCH)}: {m}" for p in BENCH.rglob("*.py") for m in _imports(p)
              if m == "epfv2_zoo.cli" or m.startswith("epfv2_zoo.commands")}
    assert upward == set()


@pytest.mark.parametrize("name", sorted(BENCHMARKS))
def test_every_benchmark_is_an_epfv2_bench_choice(name):
    args = build_parser("bench").parse_args(["bench", name])
    assert args.benchmark == name and callable(args._bench_run)
