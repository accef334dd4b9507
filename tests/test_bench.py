"""``epfv2 bench``: every benchmark module is a sub-choice, the harnesses sit below the commands (no import of
``epfv2_zoo.commands`` or ``epfv2_zoo.cli`` from ``epfv2_zoo.bench``, lazy imports included), and the benchmarks speak
the commands' grammar: the shared flags reach the measuring function (stubbed here), old flags work with a notice."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from epfv2_zoo.cli import build_parser, main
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


def _captured(monkeypatch, module, function):
    """Replace ``module.function`` by a recorder of its arguments; returns what it records."""
    calls = []
    monkeypatch.setattr(module, function, lambda *args, **kwargs: calls.append((args, kwargs)) or _STUB[function])
    return calls


class _Report:
    """What a stubbed measuring function returns: every report method the commands call prints nothing."""

    rows, models = [], []

    def line(self):
        return ""

    def table(self):
        return ""


_STUB = {"run_latency": _Report(), "measure": [], "compare": _Report(), "run": _Report()}


def test_bench_latency_takes_image_size_and_the_old_height_width_with_a_notice(monkeypatch, capsys):
    from epfv2_zoo.bench import latency

    monkeypatch.setattr(latency, "format_report", lambda report: "")
    calls = _captured(monkeypatch, latency, "run_latency")
    assert main(["bench", "latency", "--image-size", "64", "80", "--quiet"]) == 0
    assert main(["bench", "latency", "--height", "128", "--quick"]) == 0
    (new, new_kw), (old, _) = calls
    assert (new[0].height, new[0].width) == (64, 80) and new_kw["log"]("a progress line") is None
    assert (old[0].height, old[0].width) == (128, None)  # --quick: the other side is the model's own
    err = capsys.readouterr().err
    assert err.count("deprecated") == 1 and "--height is deprecated" in err and "use --image-size H W" in err


def test_bench_loader_throughput_is_a_choice_and_its_script_is_thin(monkeypatch, capsys, tmp_path, benchmark_script):
    from epfv2_zoo.bench import loader_throughput

    calls = _captured(monkeypatch, loader_throughput, "measure")
    monkeypatch.setattr(loader_throughput, "format_table", lambda rows: "| table |")
    out = tmp_path / "page.md"
    assert main(["bench", "loader-throughput", "--image-size", "32", "40", "--workers", "0", "--quiet",
                 "--out", str(out)]) == 0
    (args, kwargs), = calls
    assert args[4:6] == ((0,), (32, 40)) and kwargs["log"]("a progress line") is None
    assert "`epfv2 bench loader-throughput --sequences 2 " in out.read_text()
    script = benchmark_script("loader_throughput")
    assert script.main(["--workers", "1", "--out", str(out)]) == 0
    assert calls[1][0][4:6] == ((1,), (256, 320))  # the paper's size by default
    assert "`python benchmarks/loader_throughput.py --sequences 2 " in out.read_text()


def test_bench_compiled_tracker_takes_model_and_device(monkeypatch, capsys):
    import torch

    from epfv2_zoo.bench import compiled_tracker

    calls = _captured(monkeypatch, compiled_tracker, "compare")
    assert main(["bench", "compiled-tracker", "--model", "epfv2-tiny", "--device", "cpu", "--quiet",
                 "--repeats", "3"]) == 0
    (args, kwargs), = calls
    assert args == ("epfv2-tiny", torch.device("cpu"), 1, 3) and kwargs["log"]("a progress line") is None
    assert main(["bench", "compiled-tracker", "--device", "cuda"]) == 2  # CUDA_VISIBLE_DEVICES= in the tests
    assert "CUDA is not available" in capsys.readouterr().err and len(calls) == 1


def test_bench_quantization_takes_the_accuracy_weights_as_model(monkeypatch):
    from epfv2_zoo.bench import quantization

    calls = _captured(monkeypatch, quantization, "run")
    assert main(["bench", "quantization", "--model", "epfv2-small.synth", "--models", "epfv2-tiny", "--quiet"]) == 0
    (args, kwargs), = calls
    assert args[0] == ("epfv2-tiny",) and kwargs["weights"] == "epfv2-small.synth"


@pytest.mark.parametrize("name", ["latency", "decoder-step", "batched-streams", "quantization"])
def test_the_cpu_benchmarks_say_so_and_take_no_device(name, capsys):
    with pytest.raises(SystemExit):
        build_parser("bench").parse_args(["bench", name, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "on the CPU" in text and "--device" not in text.split("options:")[1]
    assert "--quiet" in text
