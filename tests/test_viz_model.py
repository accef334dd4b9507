"""``epfv2 viz --model ... --dataset synthetic``: load a published model, run it on a synthetic sequence, draw it."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from PIL import Image, ImageSequence

from epfv2_zoo.cli import main
from epfv2_zoo.commands.viz import synthetic_sequence
from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset, default_rig
from epfv2_zoo.hub import load, publish_model
from epfv2_zoo.models.registry import create_model
from epfv2_zoo.viz import load_predictions

SIZE = (64, 96)
FRAMES = 3


@pytest.fixture(scope="module")
def published(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    model = create_model("epfv2-tiny", num_views=4, image_size=SIZE).eval()
    out = tmp_path_factory.mktemp("hub") / "tiny-random"
    publish_model(model, default_rig(SIZE), out, "tiny-random-test", training_data="random weights (test)")
    return out


def test_viz_model_writes_the_prediction_mode_outputs(published: Path, tmp_path: Path):
    out = tmp_path / "viz"
    assert main(["viz", "--model", str(published), "--dataset", "synthetic", "--split", "test",
                 "--frames", str(FRAMES), "--out", str(out), "--video", "gif", "--dpi", "30", "--device", "cpu"]) == 0
    assert sorted(p.name for p in out.glob("frame_*.png")) == [f"frame_{t:04d}.png" for t in range(FRAMES)]
    with Image.open(out / "sequence.gif") as gif:
        assert sum(1 for _ in ImageSequence.Iterator(gif)) >= 1
    preds = load_predictions(out / "predictions.npz")
    # the drawn clip is the split's first sequence at the model's size, and the model's own forward output
    model = load(published)
    seq = SyntheticEgoDataset(SyntheticConfig(image_size=SIZE, clip_len=FRAMES, stride=FRAMES, sequence_length=FRAMES,
                                              test_sequences=1, cache=False), "test").sequence(0)
    assert preds.images.shape == (FRAMES, 4, 1, *SIZE)
    torch.testing.assert_close(torch.from_numpy(preds.images), seq.images[0], atol=1 / 255 + 1e-6, rtol=0)
    torch.testing.assert_close(torch.from_numpy(preds.gt_headset).float(), seq.joints_headset[0], atol=1e-6, rtol=0)
    with torch.no_grad():
        expected = model(seq).joints_headset[0]
    torch.testing.assert_close(torch.from_numpy(preds.pred_headset).float(), expected, atol=1e-5, rtol=1e-5)
    assert preds.pred_2d.shape == (FRAMES, 4, 26, 2) and preds.gt_2d_valid.any()


def test_viz_model_single_frame_and_errors(published: Path, tmp_path: Path, capsys):
    assert main(["viz", "--model", str(published), "--frames", "2", "--frame", "1", "--out", str(tmp_path / "one"),
                 "--dpi", "30"]) == 0
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == ["predictions.npz", "summary.png"]
    assert main(["viz", "--model", str(published), "--split", "unlabeled", "--out", str(tmp_path / "x")]) == 2
    assert "labelled synthetic split" in capsys.readouterr().err
    # --predictions and --model are exclusive
    assert main(["viz", "--model", str(published), "--predictions", "p.npz", "--out", str(tmp_path / "x")]) == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_synthetic_sequence_refuses_a_rig_of_another_size(published: Path):
    model = load(published)
    model.default_rig = default_rig((48, 64))
    with pytest.raises(ValueError, match="the model takes 4 views of \\(64, 96\\)"):
        synthetic_sequence(model, "test", 2)
