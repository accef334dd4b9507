"""Errors a user can act on: every ``epfv2`` subcommand turns a user mistake into one line on stderr and exit status 2
(the traceback only under ``--debug`` / ``EPFV2_DEBUG=1``), and the model refuses images outside [0, 1]."""

from __future__ import annotations

import pytest
import torch

from epfv2_zoo.cli import LIGHTNING_COMMANDS, ZOO_COMMANDS, main
from epfv2_zoo.models.registry import create_model

#: One user mistake per subcommand, and a phrase its one-line message must hold.
BAD = {
    "demo": (["demo", "--sequences", "0", "--out", "{tmp}/demo"], "--sequences must be in [1, 8]"),
    "info": (["info", "--model", "epfv2-r81"], "Did you mean 'epfv2-r18'"),
    "calibrate": (["calibrate", "egobody3m", "{tmp}/no-such-sequence", "--out", "{tmp}/rig.json"], "no-such-sequence"),
    "synth": (["synth", "--out", "{tmp}/s", "--frames", "0"], "1 sequences of 0 frames"),
    "prepare": (["prepare", "synthetic", "--recipe", "synthetic_tiny", "--split", "trian", "--out", "{tmp}/p"],
                "unknown split 'trian'"),
    "publish": (["publish", "{tmp}/missing.ckpt", "--name", "x", "--repo-id", "me/x"], "missing.ckpt"),
    "export": (["export", "--model", "epfv2-small.synth", "--out", "{tmp}/x.onnx", "--rig", "{tmp}/no-rig.json"], "no-rig.json"),
    "bench": (["bench", "latency", "--models", "epfv2-nope"], "epfv2-nope"),
    "viz": (["viz", "--predictions", "{tmp}/missing.npz", "--out", "{tmp}/v"], "no prediction file"),
    "track": (["track", "{tmp}/no-recording", "--rig", "{tmp}/rig.json"], "no-recording does not exist"),
    "evaluate": (["evaluate", "--model", "epfv2-small-synht"], "Did you mean 'epfv2-small.synth'"),
    "fit": (["fit", "--config", "synthetic_smal"], "Did you mean synthetic_small"),
    "validate": (["validate", "--config", "synthetic_tiny", "--trainer.max_steps", "many"], "trainer.max_steps"),
    "test": (["test", "--config", "{tmp}/nothing.yaml"], "no recipe file"),
    "predict": (["predict", "--config", "synthetic_tiny", "--no-such-option", "1"], "unrecognized arguments"),
}


def test_every_subcommand_has_a_bad_input_case():
    assert set(BAD) == set(ZOO_COMMANDS) | set(LIGHTNING_COMMANDS)


@pytest.mark.parametrize("command", sorted(BAD))
def test_a_user_mistake_is_one_line_and_exit_status_2(command, tmp_path, capsys):
    argv, phrase = BAD[command]
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"epfv2 {command}: error: ") and phrase in lines[0], lines[0]
    assert "Traceback" not in err


def test_debug_shows_the_traceback(monkeypatch):
    with pytest.raises(ValueError, match="unknown model or weight name 'epfv2-r81'"):
        main(["info", "--model", "epfv2-r81", "--debug"])
    monkeypatch.setenv("EPFV2_DEBUG", "1")
    with pytest.raises(ValueError, match="unknown model"):
        main(["info", "--model", "epfv2-r81"])


@pytest.fixture(scope="module")
def tiny():
    return create_model("epfv2-tiny").eval()


def _inputs(model, images):
    rig = model.default_rig.to_batch(images.shape[0])
    return images, rig, torch.eye(4).expand(*images.shape[:2], 4, 4).clone()


@pytest.mark.parametrize("images, message", [
    (torch.rand(1, 2, 2, 1, 64, 80) * 255, "look like 0-255 pixel values: divide by 255"),
    (torch.rand(1, 2, 2, 1, 64, 80) - 0.5, "must be in \\[0, 1\\]"),
    (torch.full((1, 2, 2, 1, 64, 80), float("nan")), "non-finite"),
    ((torch.rand(1, 2, 2, 1, 64, 80) * 255).to(torch.uint8), "255"),
])
def test_images_outside_0_1_are_refused(tiny, images, message):
    with pytest.raises(ValueError, match=message):
        tiny(*_inputs(tiny, images))
    tracker = tiny.stream()
    with pytest.raises(ValueError, match=message):
        tracker.step(images[0, 0], torch.eye(4))
