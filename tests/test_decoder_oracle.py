"""benchmarks/decoder_oracle.py: EPFv2's decoder on tokens made from the labels (or a stage-1 encoder's heatmaps)."""

from __future__ import annotations

import math

import pytest
import torch


def test_oracle_tokens_peak_at_the_token_holding_the_joint(benchmark_script):
    tokens = benchmark_script("decoder_oracle").oracle_tokens
    # joint 0 at pixel (37, 18): token row 18 // 16 = 1, column 37 // 16 = 2 of a 3 x 4 grid; joint 1 not visible
    joints = torch.tensor([[[37.0, 18.0], [5.0, 5.0]]])
    maps = tokens(joints, torch.tensor([[True, False]]), (3, 4), 16.0)
    assert maps.shape == (1, 12, 2)
    assert int(maps[0, :, 0].argmax()) == 1 * 4 + 2
    # the Gaussian of the distance to the token centre (39.5, 23.5), sigma = stride / 2
    expect = math.exp(-((39.5 - 37.0) ** 2 + (23.5 - 18.0) ** 2) / (2 * 8.0 ** 2))
    assert float(maps[0, 6, 0]) == pytest.approx(expect, rel=1e-6)
    assert float(maps[..., 1].abs().max()) == 0.0


@pytest.mark.slow
def test_trains_the_decoder_on_oracle_tokens(benchmark_script, capsys):
    curve = benchmark_script("decoder_oracle").main(
        ["--recipe", "synthetic_tiny", "--steps", "6", "--eval-every", "3", "--clips", "4", "--refine-head", "kpt"])
    assert [row["step"] for row in curve] == [3, 6]
    assert all(set(row) == {"step", "mpjpe", "wrist"} for row in curve)
    assert all(math.isfinite(row[key]) and row[key] > 0 for row in curve for key in ("mpjpe", "wrist"))
    out = capsys.readouterr().out
    assert out.startswith("synthetic_tiny: epfv2-tiny decoder on oracle tokens, 4x6 tokens a view\n")
    assert out.count("test MPJPE ") == 2
    with pytest.raises(SystemExit, match="no joint name contains 'elbow'"):
        benchmark_script("decoder_oracle").main(["--recipe", "synthetic_tiny", "--steps", "1", "--joints", "elbow"])


@pytest.mark.slow
def test_tokens_from_a_stage1_checkpoint_and_its_input_size(tmp_path, write_stage1_checkpoint, benchmark_script,
                                                             capsys):
    oracle = benchmark_script("decoder_oracle")
    ckpt = write_stage1_checkpoint(tmp_path / "stage1_64x96.ckpt", (64, 96))  # synthetic_tiny's input size
    curve = oracle.main(["--recipe", "synthetic_tiny", "--heatmap", str(ckpt), "--steps", "2", "--clips", "4"])
    assert [row["step"] for row in curve] == [2] and math.isfinite(curve[0]["mpjpe"])
    assert "decoder on heatmaps of " in capsys.readouterr().out
    other = write_stage1_checkpoint(tmp_path / "stage1_64x80.ckpt", (64, 80))
    with pytest.raises(SystemExit, match=r"trained at \(64, 80\)"):
        oracle.main(["--recipe", "synthetic_tiny", "--heatmap", str(other), "--steps", "1"])
