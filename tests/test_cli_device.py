"""``--device``: one resolver for every command that runs a network; ``auto`` is the CPU on a machine without CUDA, an
unavailable device is one line and exit status 2, and the device reaches the loaded network."""

from __future__ import annotations

import importlib

import pytest
import torch

from epfv2_zoo.cli import main
from epfv2_zoo.commands.device import resolve_device

#: Each command that runs a network, with the arguments it needs to get as far as loading the weights.
COMMANDS = {"demo": ["demo", "--out", "{tmp}/d"], "evaluate": ["evaluate", "--model", "epfv2-small.synth"],
            "viz": ["viz", "--model", "epfv2-small.synth", "--out", "{tmp}/v"],
            "track": ["track", "{tmp}/no-recording", "--rig", "{tmp}/rig.json"]}


def test_auto_and_cpu_are_the_cpu_here():
    assert not torch.cuda.is_available()  # the tests run CUDA-less (CUDA_VISIBLE_DEVICES=)
    assert resolve_device("auto") == torch.device("cpu") == resolve_device("cpu")


@pytest.mark.parametrize("name, message", [("cuda", "CUDA is not available here"),
                                           ("cuda:1", "CUDA is not available here"),
                                           ("tpu", "must be auto, cpu, cuda or cuda:N, got 'tpu'"),
                                           ("cuda:x", "must be auto, cpu, cuda or cuda:N")])
def test_a_device_this_machine_lacks_is_refused(name, message):
    with pytest.raises(ValueError, match=message):
        resolve_device(name)


def test_with_a_gpu_auto_is_cuda_and_a_missing_index_is_refused(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    assert resolve_device("auto") == torch.device("cuda") and resolve_device("cuda:0") == torch.device("cuda:0")
    with pytest.raises(ValueError, match="has 1 CUDA GPU\\(s\\), cuda:0 to cuda:0"):
        resolve_device("cuda:1")


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_device_cuda_without_cuda_is_one_line_and_exit_status_2(command, tmp_path, capsys):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in COMMANDS[command]] + ["--device", "cuda"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"epfv2 {command}: error: --device cuda: CUDA is not available")
    assert "Traceback" not in err


@pytest.mark.parametrize("command, module", [("demo", "epfv2_zoo.hub"), ("viz", "epfv2_zoo.hub"),
                                             ("evaluate", "epfv2_zoo.hub.load")])
@pytest.mark.parametrize("device", ["cpu", "auto"])
def test_the_weights_are_loaded_onto_the_device(command, module, device, tmp_path, monkeypatch, capsys):
    seen = []

    def load(name, map_location=None, **kwargs):  # None: the command did not say where
        seen.append(map_location)
        raise ValueError("stop after the load")

    monkeypatch.setattr(importlib.import_module(module), "load", load)  # the module, not the function of its name
    argv = [a.replace("{tmp}", str(tmp_path)) for a in COMMANDS[command]] + ["--device", device]
    assert main(argv) == 2 and "stop after the load" in capsys.readouterr().err
    assert seen == [torch.device("cpu")]
