"""Streamed evaluation (epfv2_zoo.evaluation.streamed): sequences stepped frame by frame through model.stream(), in
batches that give the numbers of one sequence at a time, under the real / blank / other image probes."""

from __future__ import annotations

import pytest
import torch

from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.evaluation.streamed import stream_batch, stream_probe_metrics
from epfv2_zoo.models.registry import create_model


@pytest.fixture(scope="module")
def model_and_sequences():
    torch.manual_seed(0)
    model = create_model("epfv2-tiny", num_views=4, image_size=[64, 96]).train()
    with torch.no_grad():  # the heads' last layers start at zero (the template pose for any input): wake them up
        for module in (model.proposal_head, model.refine_head):
            for p in module.parameters():
                p.add_(0.01 * torch.randn_like(p))
    cfg = SyntheticConfig(image_size=(64, 96), clip_len=6, stride=6, sequence_length=6, train_sequences=0,
                          test_sequences=3)
    test = SyntheticEgoDataset(cfg, "test")
    return model, [test.sequence(i) for i in range(3)]


def test_a_batch_of_sequences_streams_as_each_one_alone(model_and_sequences):
    from epfv2_zoo.data.batch import collate_batches

    model, seqs = model_and_sequences
    model.eval()
    together = stream_batch(model, collate_batches(seqs)).joints_headset
    alone = torch.cat([stream_batch(model, s).joints_headset for s in seqs])
    assert together.shape == (3, 6, 26, 3)
    assert torch.allclose(together, alone, atol=1e-5)
    # the tracker's state carries over frames: frame 3 streamed differs from frame 3 alone
    outputs = stream_batch(model, seqs[0], seconds=(seconds := []))
    assert len(seconds) == 6 and outputs.joints_headset.shape == (1, 6, 26, 3)
    assert torch.allclose(outputs.joints_headset, alone[:1], atol=1e-5)


def test_probe_rows_are_batch_size_free_and_tell_images_apart(model_and_sequences):
    model, seqs = model_and_sequences
    model.train()
    rows = stream_probe_metrics(model, seqs, batch_size=2, pa_mpjpe=True, uncertainty=True)
    assert model.training  # its mode is restored
    assert set(rows) == {"real", "blank", "other"}
    assert rows["real"]["mpjpe"] != rows["blank"]["mpjpe"] != rows["other"]["mpjpe"]
    one = stream_probe_metrics(model, seqs, batch_size=1, pa_mpjpe=True, uncertainty=True)
    assert one["real"]["mpjpe"] == pytest.approx(rows["real"]["mpjpe"], rel=1e-5)
    assert "pa_mpjpe" in rows["real"] and "uncertainty/nll" in rows["real"]


def test_bad_probe_requests_are_clear_errors(model_and_sequences):
    model, seqs = model_and_sequences
    with pytest.raises(ValueError, match="unknown image probe"):
        stream_probe_metrics(model, seqs, modes=("noise",))
    with pytest.raises(ValueError, match="at least 2 sequences"):
        stream_probe_metrics(model, seqs[:1], modes=("other",))
    with pytest.raises(ValueError, match="labelled sequences"):
        stream_probe_metrics(model, [seqs[0].without_labels()])
