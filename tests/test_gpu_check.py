"""benchmarks/gpu_check.py without a GPU: it says so, skips the GPU parts and runs the pipeline as a CPU smoke."""

from __future__ import annotations

import json

import pytest
import torch


@pytest.mark.slow
@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the CPU path; on a GPU machine run the script itself")
def test_gpu_check_runs_as_a_cpu_smoke(tmp_path, capsys, benchmark_script):
    script = benchmark_script("gpu_check")
    out = tmp_path / "report.md"
    assert script.main(["--steps", "3", "--sequences", "1", "--workers", "1", "--work", str(tmp_path / "w"),
                        "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "no CUDA device" in captured.err
    page = out.read_text()
    assert "CPU smoke of the GPU check (not a measurement)" in page and "| eager fp32 |" in page
    report = json.loads(out.with_suffix(".json").read_text())
    assert report["gpu"] is False and report["recipe"] == "synthetic_tiny" and report["shard_clips"] == 10
    assert report["training"]["steps"] == 2 and report["training"]["steps_per_s"] > 0  # 3 steps, 1 of warm-up
    assert set(report["latency_ms"]) == {"eager fp32"} and report["latency_ms"]["eager fp32"] > 0
