"""One CLI grammar (issue 30): every zoo command, down to each ``bench`` benchmark and each ``prepare`` source, takes
``--quiet``; every one that runs a network takes ``--device``, and the ones that do not are listed here with their
reason; ``--model`` is the weights flag wherever a command takes weights. Then ``epfv2 export --device``: the CPU
export passes its check, quietly, and a device this machine lacks is one line before anything is written.

(``fit / validate / test / predict`` are LightningCLI's, with its own grammar: ``--trainer.accelerator``.)
"""

from __future__ import annotations

import argparse

import numpy as np
import pytest
import torch

from epfv2_zoo.cli import ZOO_COMMANDS, build_parser, main
from epfv2_zoo.commands.flags import DeprecatedAlias

#: The commands (``command`` or ``command sub``) without ``--device``, each with why: none runs a network, or it
#: measures the CPU by definition (then its --help says so).
NO_DEVICE = {
    "calibrate": "fits camera models to 3D-2D joint pairs (scipy); no network",
    "synth": "renders synthetic sequences to disk; no network",
    "prepare egobody3m": "decodes and resizes frames into shards; no network",
    "prepare ego4view": "decodes and resizes frames into shards; no network",
    "prepare synthetic": "renders and writes shards; no network",
    "prepare folder": "decodes and resizes frames into shards; no network",
    "publish": "reads a checkpoint and writes its weights out; no network",
    "bench latency": "CPU latency by definition",
    "bench quantization": "int8 onnxruntime runs on the CPU",
    "bench decoder-step": "the profile and the GEMM peak are the CPU's",
    "bench batched-streams": "the dispatch cost it measures is the CPU's",
    "bench loader-throughput": "loader workers on the CPU; no network",
}
#: Of those, the ones whose --help says why (the others' reason is their one-line help: no network in sight).
SAYS_WHY = {"publish": "no --device", "bench latency": "no --device", "bench quantization": "no --device",
            "bench decoder-step": "no --device", "bench batched-streams": "no --device",
            "bench loader-throughput": "no network"}
#: The commands that take weights (a name load() takes, or a registered architecture): all by ``--model``. ``publish``
#: takes a checkpoint file (its ``--name`` is the name it publishes under); ``latency`` / ``decoder-step`` take several
#: architectures (``--models``).
TAKES_WEIGHTS = {"demo", "track", "evaluate", "info", "export", "viz", "bench quantization", "bench batched-streams",
                 "bench compiled-tracker"}


def _leaves(parser: argparse.ArgumentParser, name: str):
    """``(name, parser)`` of every runnable (sub)command under ``parser``."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield name, parser
        return
    for sub_name, sub in subs[0].choices.items():
        yield from _leaves(sub, f"{name} {sub_name}")


def _commands() -> dict[str, argparse.ArgumentParser]:
    out = {}
    for command in ZOO_COMMANDS:
        top = build_parser(command)
        subs = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
        out.update(_leaves(subs.choices[command], command))
    return out


COMMANDS = _commands()


def _options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {s: a for a in parser._actions for s in a.option_strings}


def test_the_walk_finds_every_command_and_benchmark():
    from epfv2_zoo.commands.bench import BENCHMARKS

    assert {n.split()[0] for n in COMMANDS} == set(ZOO_COMMANDS)
    assert {n.split()[1] for n in COMMANDS if n.startswith("bench ")} == set(BENCHMARKS)
    assert {n for n in COMMANDS if n.startswith("prepare ")} == {f"prepare {k}" for k in
                                                                  ("egobody3m", "ego4view", "synthetic", "folder")}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_takes_quiet(name):
    quiet = _options(COMMANDS[name]).get("--quiet")
    assert quiet is not None and quiet.dest == "quiet" and quiet.help != argparse.SUPPRESS, name


def test_the_commands_without_device_are_the_listed_ones():
    without = {n for n, p in COMMANDS.items() if "--device" not in _options(p)}
    assert without == set(NO_DEVICE)
    for name, p in COMMANDS.items():
        if name not in NO_DEVICE:
            device = _options(p)["--device"]
            assert device.dest == "device" and device.default == "auto", name


@pytest.mark.parametrize("name", sorted(SAYS_WHY))
def test_a_command_without_device_says_why_in_its_help(name):
    text = " ".join(COMMANDS[name].format_help().split())
    assert SAYS_WHY[name] in text, name


def test_model_is_the_weights_flag():
    taking = set()
    for name, p in COMMANDS.items():
        options = _options(p)
        assert "--weights" not in options and "--checkpoint" not in options, name
        model = options.get("--model")
        if model is None:
            continue
        if model.help == argparse.SUPPRESS:  # calibrate's old spelling of --camera-model, with a notice
            assert isinstance(model, DeprecatedAlias), name
            continue
        assert model.dest == "model" and model.metavar in ("NAME", None), name
        taking.add(name)
    assert taking == TAKES_WEIGHTS
    for name in TAKES_WEIGHTS:  # the old spellings of the weights (--name, a positional) are hidden aliases of it
        for action in COMMANDS[name]._actions:
            if action.dest == "model" and "--model" not in action.option_strings:
                assert action.help == argparse.SUPPRESS, (name, action.option_strings)


def test_ablations_takes_device_and_its_old_accelerator_spelling(capsys):
    from epfv2_zoo.bench.study.runner import lightning_device

    parse = build_parser("bench").parse_args
    assert parse(["bench", "ablations"]).device == "auto"
    assert parse(["bench", "ablations", "--accelerator", "gpu"]).device == "cuda"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--accelerator is deprecated" in err and "use --device" in err
    assert lightning_device(torch.device("cpu")) == ("cpu", 1)
    assert lightning_device(torch.device("cuda:1")) == ("gpu", [1]) and lightning_device("cuda") == ("gpu", [0])
    assert main(["bench", "ablations", "--list", "--device", "cuda"]) == 2
    assert "--device cuda: CUDA is not available" in capsys.readouterr().err


def test_quiet_turns_the_hub_bars_off_for_the_command_and_back_on(monkeypatch):
    from huggingface_hub.utils import are_progress_bars_disabled

    from epfv2_zoo.commands import info
    from epfv2_zoo.commands.flags import hub_progress_bars

    before = are_progress_bars_disabled()
    with hub_progress_bars(enabled=False):
        assert are_progress_bars_disabled()
    assert are_progress_bars_disabled() == before
    with hub_progress_bars(enabled=True):
        assert are_progress_bars_disabled() == before
    # every zoo command: what the Hub shows while the command runs (a download in demo, evaluate, track, viz ...)
    seen = []
    monkeypatch.setattr(info, "run", lambda args: seen.append(are_progress_bars_disabled()) or 0)
    assert main(["info", "--list", "--quiet"]) == 0 and main(["info", "--list"]) == 0
    assert seen == [True, before] and are_progress_bars_disabled() == before


def test_info_counts_flops_on_the_device_with_a_status_line_that_quiet_leaves_out(capsys):
    assert main(["info", "--model", "epfv2-tiny", "--device", "cpu"]) == 0
    captured = capsys.readouterr()
    assert "FLOPs per frame" in captured.out and "[info] counting the FLOPs of epfv2-tiny" in captured.err
    assert "on cpu" in captured.err
    assert main(["info", "--model", "epfv2-tiny", "--quiet", "--no-flops"]) == 0
    assert capsys.readouterr().err == ""
    assert main(["info", "--model", "epfv2-tiny", "--device", "cuda"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--device cuda: CUDA is not available" in err


def test_export_on_the_cpu_quietly_writes_a_file_that_passes_its_check(tmp_path, capsys):
    out = tmp_path / "tiny.onnx"
    argv = ["export", "--model", "epfv2-tiny", "--random-weights", "--device", "cpu", "--out", str(out),
            "--frames", "2"]
    assert main([*argv, "--quiet"]) == 0
    captured = capsys.readouterr()
    assert out.is_file() and "PASS" in captured.out and "traced on cpu" in captured.out
    assert "check (clip)" not in captured.err  # no progress bar
    first = out.read_bytes()
    assert main(argv) == 0
    assert "check (clip)" in capsys.readouterr().err  # the check's progress bar, on stderr
    assert out.read_bytes() == first  # the same graph on every call (seeded random weights)


def test_export_to_a_device_this_machine_lacks_is_one_line_before_anything_is_written(tmp_path, capsys):
    assert not torch.cuda.is_available()  # the tests run CUDA-less
    out = tmp_path / "sub" / "x.onnx"
    assert main(["export", "--model", "epfv2-tiny", "--random-weights", "--device", "cuda", "--out", str(out),
                 "--quiet"]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert captured.err.startswith("epfv2 export: error: --device cuda: CUDA is not available here")
    assert captured.out == "" and not (tmp_path / "sub").exists()


def test_export_device_helpers_restore_tf32_and_bring_tensors_to_the_cpu():
    from epfv2_zoo.export.device import exact_float32, model_device, to_numpy

    before = torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32
    with exact_float32():
        assert not torch.backends.cuda.matmul.allow_tf32 and not torch.backends.cudnn.allow_tf32
    assert (torch.backends.cuda.matmul.allow_tf32, torch.backends.cudnn.allow_tf32) == before
    assert model_device(torch.nn.Linear(2, 2)) == torch.device("cpu") == model_device(torch.nn.ReLU())
    assert isinstance(to_numpy(torch.ones(2, requires_grad=True)), np.ndarray)
