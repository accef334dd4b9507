"""benchmarks/heatmap_joint_errors.py: a stage-1 checkpoint's per-joint 2D error on synthetic test frames."""

from __future__ import annotations

import pytest


@pytest.mark.slow
def test_reports_median_mean_and_far_share(tmp_path, write_stage1_checkpoint, benchmark_script, capsys):
    ckpt = write_stage1_checkpoint(tmp_path / "stage1.ckpt")
    rows = benchmark_script("heatmap_joint_errors").main([str(ckpt), "--sequences", "1", "--far", "12"])
    assert len(rows) == 26 and set(rows["b_l_wrist"]) == {"median", "mean", "far", "visible"}
    seen = [row for row in rows.values() if row["visible"] > 0]
    assert seen
    for row in seen:
        assert 0.0 <= row["far"] <= 1.0 and 0.0 <= row["median"] and 0.0 <= row["mean"]
    assert "over 12 px in " in capsys.readouterr().out
