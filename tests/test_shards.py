"""litdata shards (epfv2_zoo.data.shards, `epfv2 prepare`): every clip equals the folder reader's, the manifest, the
errors, and a killed job resumed with nothing lost or written twice."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from epfv2_zoo.cli import main
from epfv2_zoo.data.shards import (MANIFEST, EgoShardDataset, ShardManifest, ShardSource, decode_clip, encode_clip,
                                   prepare_shards, read_manifest, shard_rig)
from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.geometry.rig import Rig
from epfv2_zoo.train.data import ShardDataModule

REPO = Path(__file__).resolve().parents[1]
LABELS = ("world_from_headset", "joints_world", "joints_headset", "joints_2d", "visibility", "joint_valid",
          "frame_valid", "body_scales", "subject", "frame_indices")


def assert_same_clip(shard, ref, image_atol: float) -> None:
    assert shard.sequence_ids == ref.sequence_ids
    assert (shard.images - ref.images).abs().max().item() <= image_atol
    for name in LABELS:
        a, b = getattr(shard, name), getattr(ref, name)
        assert (a is None) == (b is None), name
        if a is not None:
            assert a.dtype == b.dtype and torch.equal(a, b), name
    for name in ("model_ids", "params", "image_size", "headset_from_camera"):
        assert torch.equal(getattr(shard.rig, name), getattr(ref.rig, name)), name
    assert shard.rig.model_names == ref.rig.model_names


def test_every_clip_equals_the_readers_clip(smoke_shards):
    source, out = smoke_shards("train")
    reference = source.build()
    shards = EgoShardDataset(out)
    assert len(shards) == len(reference) == 6
    for i in range(len(reference)):
        assert_same_clip(shards[i], reference[i], image_atol=0.5 / 255 + 1e-7)


def test_codec_round_trip_raw_and_jpeg():
    ref = SyntheticEgoDataset(SyntheticConfig(image_size=(64, 96), clip_len=2, sequence_length=8,
                                              train_sequences=1), "train")[0]
    assert_same_clip(decode_clip(encode_clip(ref, "raw")), ref, image_atol=0.5 / 255 + 1e-7)
    jpeg = encode_clip(ref, "jpeg")
    assert jpeg["images"].numel() < encode_clip(ref, "raw")["images"].numel()  # compressed
    decoded = decode_clip(jpeg)
    assert (decoded.images - ref.images).abs().mean().item() < 2 / 255  # lossy, but close on average
    assert_same_clip(decoded, ref, image_atol=0.2)
    with pytest.raises(ValueError, match="batch size 1"):
        encode_clip(type(ref)(images=ref.images.repeat(2, 1, 1, 1, 1, 1), rig=type(ref.rig).cat([ref.rig] * 2)))
    with pytest.raises(ValueError, match="image_format"):
        encode_clip(ref, "png")


def test_manifest_records_source_rig_size_and_command(smoke_shards):
    source, out = smoke_shards("train")
    manifest = read_manifest(out)
    assert manifest.complete and manifest.num_clips == manifest.source_clips == 6
    assert manifest.source == source.describe() and manifest.source["kind"] == "synthetic"
    assert manifest.image_size == (64, 96) and manifest.image_format == "raw"
    assert manifest.command == ["test"] and manifest.versions["litdata"]
    assert Rig.from_dict(manifest.rig) == source.build().rig == EgoShardDataset(out).rig == shard_rig(out)
    assert ShardDataModule(val=out).default_rig == source.build().rig  # read from the manifest
    assert shard_rig("s3://bucket/shards") is None  # a remote folder: no manifest to read


def test_a_finished_folder_is_left_alone_and_other_sources_are_refused(smoke_shards, tmp_path):
    source, out = smoke_shards("train")
    before = sorted(p.name for p in Path(out).iterdir())
    assert prepare_shards(source, out, progress=False).num_clips == 6  # no work: already complete
    assert sorted(p.name for p in Path(out).iterdir()) == before
    other = ShardSource("synthetic", source.config, split="val")
    with pytest.raises(ValueError, match="another source"):
        prepare_shards(other, out, progress=False)
    (tmp_path / "notes.txt").write_text("not shards")
    with pytest.raises(ValueError, match="not a shard folder"):
        prepare_shards(source, tmp_path, progress=False)
    with pytest.raises(ValueError, match="not a shard folder"):
        EgoShardDataset(tmp_path)
    with pytest.raises(ValueError, match="num_workers"):
        prepare_shards(source, tmp_path / "new", num_workers=0)
    with pytest.raises(ValueError, match="unknown shard source"):
        ShardSource("mp4", source.config)
    with pytest.raises(ValueError, match="needs a"):
        ShardSource("egobody3m", source.config)


def test_an_unfinished_folder_is_refused_by_the_reader(smoke_shards, tmp_path):
    _, out = smoke_shards("train")
    manifest = ShardManifest.load(out)
    manifest.complete = False
    (tmp_path / "copy").mkdir()
    manifest.save(tmp_path / "copy")
    with pytest.raises(ValueError, match="unfinished.*run the command"):
        EgoShardDataset(tmp_path / "copy")


def test_egobody3m_layout_through_the_cli(tmp_path, capsys):
    from epfv2_zoo.data.egobody3m import EgoBody3MConfig, EgoBody3MDataset

    data = tmp_path / "eb3m"
    assert main(["synth", "--out", str(data), "--sequences", "1", "--frames", "8", "--image-size", "48", "64",
                 "--quiet"]) == 0
    out = tmp_path / "shards"
    capsys.readouterr()
    assert main(["prepare", "egobody3m", str(data), "--rig", str(data / "rig.json"), "--split", "train",
                 "--image-size", "32", "40", "--clip-len", "4", "--out", str(out), "--format", "jpeg",
                 "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["clips"] == 2 and summary["image_size"] == [32, 40] and summary["format"] == "jpeg"
    reference = EgoBody3MDataset(EgoBody3MConfig(root=str(data), rig_file=str(data / "rig.json"),
                                                 splits_file=str(data / "splits.json"), image_size=(32, 40),
                                                 clip_len=4))
    shards = EgoShardDataset(out)
    for i in range(len(reference)):
        assert_same_clip(shards[i], reference[i], image_atol=0.25)
    assert read_manifest(out).source["config"]["image_size"] == [32, 40]


def test_prepare_user_errors_are_one_line(tmp_path, capsys):
    assert main(["prepare", "egobody3m", str(tmp_path / "missing"), "--rig", str(tmp_path / "rig.json"),
                 "--image-size", "32", "40", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "splits file" in err
    assert main(["prepare", "synthetic", "--recipe", "egobody3m_r18", "--out", str(tmp_path / "o")]) == 2
    assert "does not train on the synthetic rig" in capsys.readouterr().err


@pytest.mark.slow
def test_a_killed_job_resumes_with_every_clip_once(tmp_path):
    """SIGKILL `epfv2 prepare` once litdata has checkpointed some clips; the same command finishes the job."""
    out = tmp_path / "shards"
    cmd = [sys.executable, "-m", "epfv2_zoo.cli", "prepare", "synthetic", "--recipe", "synthetic_tiny", "--split",
           "train", "--out", str(out), "--workers", "1", "--quiet"]
    env = dict(os.environ, HF_HUB_OFFLINE="1", OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        checkpoints = list(out.rglob("*checkpoint*")) if out.exists() else []
        if any(p.is_file() for p in checkpoints):
            break
        time.sleep(0.2)
    assert proc.poll() is None, "the job ended before it could be killed: " + proc.stderr.read().decode()[-2000:]
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not read_manifest_or_none(out)
    done = subprocess.run(cmd, env=env, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    shards = EgoShardDataset(out)
    reference = SyntheticEgoDataset(SyntheticConfig(**json.loads((out / MANIFEST).read_text())["source"]["config"]),
                                    "train")
    keys = [(shards[i].sequence_ids[0], int(shards[i].frame_indices[0, 0])) for i in range(len(shards))]
    expected = [(reference[i].sequence_ids[0], int(reference[i].frame_indices[0, 0])) for i in range(len(reference))]
    assert len(keys) == len(set(keys)) == len(expected)
    assert sorted(keys) == sorted(expected)


def read_manifest_or_none(out: Path):
    try:
        return read_manifest(out)
    except ValueError:
        return None


def test_loader_throughput_benchmark_runs_and_writes_its_table(tmp_path, capsys, benchmark_script):
    bench = benchmark_script("loader_throughput")
    out = tmp_path / "table.md"
    assert bench.main(["--sequences", "1", "--frames", "8", "--clip-len", "4", "--scale", "0.1", "--workers", "0",
                       "--image-size", "32", "40", "--seconds", "0.05", "--out", str(out)]) == 0
    page = out.read_text()
    assert "python benchmarks/loader_throughput.py --sequences 1" in page and "CPU:" in page
    rows = [line for line in page.splitlines() if line.startswith("| raw folder") or line.startswith("| shards")]
    assert len(rows) == 2 and rows[0].split("|")[-2].strip() == "1.0"
    assert float(rows[1].split("|")[3].replace(",", "")) > 0  # views/s of the shards


def test_ego4view_layout_through_the_cli(ego4view_root, tmp_path, capsys):
    """Single RGB frames without a headset pose: kept as they are."""
    from epfv2_zoo.data.ego4view import Ego4ViewConfig, Ego4ViewDataset

    root, _ = ego4view_root
    out = tmp_path / "e4v_shards"
    assert main(["prepare", "ego4view", str(root), "--calibration", str(root / "calib"), "--image-size", "32", "48",
                 "--out", str(out), "--quiet"]) == 0
    reference = Ego4ViewDataset(Ego4ViewConfig(root=str(root), calibration_dir=str(root / "calib"),
                                               image_size=(32, 48)))
    shards = EgoShardDataset(out)
    assert len(shards) == len(reference) == 6
    for i in range(len(reference)):
        assert_same_clip(shards[i], reference[i], image_atol=0.5 / 255 + 1e-7)
        assert shards[i].world_from_headset is None and shards[i].rig.params.dtype == reference[i].rig.params.dtype


def test_prepare_leaves_the_process_start_method_alone(smoke_shards):
    """litdata.optimize forces "spawn" process-wide; prepare_shards restores it (later DataLoaders fork quickly)."""
    import multiprocessing

    smoke_shards("train")
    before = multiprocessing.get_start_method(allow_none=True)
    source, out = smoke_shards("val")
    assert multiprocessing.get_start_method(allow_none=True) == before
