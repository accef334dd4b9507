"""benchmarks/train_test_gap.py: a stage-2 checkpoint scored on clips of its training and its test split."""

from __future__ import annotations

import math

import pytest

from epfv2_zoo.geometry.rig import EXAMPLE_RIG_PATH, Rig
from epfv2_zoo.models.registry import create_model


@pytest.mark.slow
def test_scores_both_splits_for_refined_proposal_and_mean_pose(tmp_path, write_checkpoint, benchmark_script, capsys):
    model = create_model("epfv2-tiny", num_views=4, image_size=(64, 96)).eval()  # synthetic_tiny's network
    ckpt = write_checkpoint(tmp_path / "tiny.ckpt", model, Rig.load(EXAMPLE_RIG_PATH), recipe="synthetic_tiny")
    rows = benchmark_script("train_test_gap").main([str(ckpt), "--clips", "4", "--joints", "wrist"])
    assert set(rows) == {"train", "test"}
    for row in rows.values():
        base = {f"{kind} {part}" for kind in ("refined", "proposal", "mean pose") for part in ("all", "wrist")}
        by_views = {k: v for k, v in row.items() if k.startswith("refined wrist, seen in ")}
        assert set(row) == base | set(by_views) and by_views
        assert all(math.isfinite(v) and v > 0 for v in row.values())
        # the wrists' error is the share-weighted mean of its per-view-count errors
        assert min(by_views.values()) - 1e-4 <= row["refined wrist"] <= max(by_views.values()) + 1e-4
        # an untrained network is no better than the split's own mean pose
        assert row["refined all"] > row["mean pose all"]
    out = capsys.readouterr().out
    assert out.startswith("train (4 clips): refined all ") and "\ntest  (4 clips): " in out
    assert out.count("refined wrist by the views that see it: ") == 2
    with pytest.raises(SystemExit, match="no joint name contains 'elbow'"):
        benchmark_script("train_test_gap").main([str(ckpt), "--clips", "4", "--joints", "elbow"])
