"""``epfv2 synth``: synthetic sequences -> EgoBody3M files on disk -> the EgoBody3M loader, and the preview PNG."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from PIL import Image

from epfv2_zoo.cli import main
from epfv2_zoo.data.egobody3m import EgoBody3MConfig, EgoBody3MDataset
from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.data.synthetic.export import egobody3m_sequence_id, update_splits_file
from epfv2_zoo.geometry.rig import Rig
from epfv2_zoo.geometry.transforms import apply_transform, invert_transform

H, W = 64, 96
FRAMES, CLIP, SEED = 12, 4, 3


def _synth(out: Path, *extra: str) -> int:
    return main(["synth", "--out", str(out), "--format", "egobody3m", "--quiet", *extra])


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synth") / "egobody3m_synth"
    assert _synth(out, "--sequences", "1", "--split", "test", "--frames", str(FRAMES), "--image-size", str(H), str(W),
                  "--seed", str(SEED)) == 0
    return out


@pytest.fixture(scope="module")
def reference() -> SyntheticEgoDataset:
    cfg = SyntheticConfig(image_size=(H, W), clip_len=CLIP, stride=CLIP, sequence_length=FRAMES, test_sequences=1,
                          seed=SEED)
    return SyntheticEgoDataset(cfg, "test")


def test_layout_and_json_keys(exported: Path, egobody3m_sample_dir: Path):
    seq = egobody3m_sequence_id("test", 0, SEED)
    assert seq.isdigit()
    assert json.loads((exported / "splits.json").read_text()) == {"train": [], "validation": [], "test": [seq]}
    files = sorted(p.name for p in (exported / seq).iterdir())
    assert files == sorted([f"frame{t:04d}.json" for t in range(FRAMES)]
                           + [f"frame{t:04d}_cam{k}.jpg" for t in range(FRAMES) for k in range(4)])
    with Image.open(exported / seq / "frame0000_cam1.jpg") as img:
        assert img.format == "JPEG" and img.mode == "L" and img.size == (W, H)
    real_text = (egobody3m_sample_dir / "frame0000.json").read_text()
    text = (exported / seq / "frame0005.json").read_text()
    ours = json.loads(text)
    assert list(ours) == list(json.loads(real_text))  # same keys, same order
    assert text.startswith('{\n  "frame_index": 5,\n  "world_from_headset_xf_cm": [\n    [\n      ')
    assert text.endswith("\n}") == real_text.endswith("\n}")
    assert ours["annotation_level"] == 0
    # every joint of every camera is listed, including points behind it and off-image projections
    proj = torch.tensor([[json.loads((exported / seq / f"frame{t:04d}.json").read_text())[
        f"projected_joint_positions_cam{k}_px"] for k in range(4)] for t in range(FRAMES)])
    assert proj.shape == (FRAMES, 4, 26, 3)
    assert (proj[..., 2] < 0).any() and (proj[..., 2] > 0).any()
    assert torch.isfinite(proj).all()
    assert Rig.load(exported / "rig.json").to_dict() == Rig.from_dict(
        SyntheticEgoDataset(SyntheticConfig(image_size=(H, W)), "test").rig.to_dict()).to_dict()


def test_round_trip_through_the_loader(exported: Path, reference: SyntheticEgoDataset):
    loaded = EgoBody3MDataset(EgoBody3MConfig(root=str(exported), rig_file=str(exported / "rig.json"),
                                              splits_file=str(exported / "splits.json"), split="test",
                                              clip_len=CLIP, image_size=(H, W)))
    assert len(loaded) == len(reference) == FRAMES // CLIP
    band = 0
    for i in range(len(loaded)):
        a, b = loaded[i], reference[i]
        assert a.frame_indices.tolist() == b.frame_indices.tolist()
        torch.testing.assert_close(a.world_from_headset, b.world_from_headset, atol=1e-5, rtol=0)
        torch.testing.assert_close(a.joints_world, b.joints_world, atol=1e-4, rtol=0)
        torch.testing.assert_close(a.joints_headset, b.joints_headset, atol=1e-4, rtol=0)
        torch.testing.assert_close(a.joints_2d, b.joints_2d, atol=1e-3, rtol=0)
        torch.testing.assert_close(a.rig.params, b.rig.params, atol=1e-6, rtol=0)
        torch.testing.assert_close(a.rig.headset_from_camera, b.rig.headset_from_camera, atol=1e-6, rtol=0)
        err = (a.images - b.images).abs().mean()
        assert a.images.shape == b.images.shape and err < 0.02, float(err)
        # visibility: the loader's rule (depth > 0, 0 <= u < W, 0 <= v < H) on the in-memory labels ...
        depth = apply_transform(invert_transform(b.rig.headset_from_camera[0])[None],
                                b.joints_headset[0][:, None])[..., 2]
        u, v = b.joints_2d[0, ..., 0], b.joints_2d[0, ..., 1]
        rule = (depth > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        assert torch.equal(a.visibility[0], rule)
        # ... equals the synthetic visibility except within half a pixel of the border (the two pixel extents)
        near_border = (u.abs() < 0.5) | ((u - W).abs() < 0.5) | (v.abs() < 0.5) | ((v - H).abs() < 0.5)
        differ = a.visibility != b.visibility
        assert not (differ[0] & ~near_border).any()
        band += int(differ.sum())
        assert a.visibility.any()
    assert band <= 0.02 * len(loaded) * CLIP * 4 * 26


def test_a_three_camera_headset_in_the_egobody3m_layout_round_trips(tmp_path: Path):
    """Headset B written in EgoBody3M's layout (cam0..cam2) is read back with 3 views: the layout of the fine-tuning
    recipe's own-headset data."""
    out = tmp_path / "headset_b"
    assert _synth(out, "--rig", "headset-b", "--sequences", "1", "--split", "headset_b_test", "--frames", str(CLIP),
                  "--image-size", str(H), str(W), "--seed", str(SEED)) == 0
    cfg = SyntheticConfig(image_size=(H, W), clip_len=CLIP, stride=CLIP, sequence_length=CLIP,
                          headset_b_test_sequences=1, seed=SEED)
    reference = SyntheticEgoDataset(cfg, "headset_b_test")[0]
    loaded = EgoBody3MDataset(EgoBody3MConfig(root=str(out), rig_file=str(out / "rig.json"),
                                              splits_file=str(out / "splits.json"), split="test", clip_len=CLIP,
                                              image_size=(H, W)))
    assert len(loaded) == 1
    clip = loaded[0]
    assert clip.images.shape == (1, CLIP, 3, 1, H, W) and clip.visibility.shape == (1, CLIP, 3, 26)
    torch.testing.assert_close(clip.joints_headset, reference.joints_headset, atol=1e-4, rtol=0)
    torch.testing.assert_close(clip.joints_2d, reference.joints_2d, atol=1e-3, rtol=0)
    seq = next(p for p in out.iterdir() if p.is_dir())
    (seq / "frame0001_cam2.jpg").unlink()  # the third camera's file is required like the others
    with pytest.raises(ValueError, match="frame0001_cam2.jpg"):
        EgoBody3MDataset(EgoBody3MConfig(root=str(out), rig_file=str(out / "rig.json"),
                                         splits_file=str(out / "splits.json"), split="test", clip_len=CLIP,
                                         image_size=(H, W)))


def test_same_seed_same_files(tmp_path: Path, capsys):
    args = ("--sequences", "1", "--frames", "2", "--image-size", "24", "32")
    assert _synth(tmp_path / "a", *args) == 0 and _synth(tmp_path / "b", *args) == 0
    assert _synth(tmp_path / "c", *args, "--seed", "1") == 0
    files_a = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert len(files_a) == 2 * 5 + 2
    for rel in files_a:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    assert json.loads((tmp_path / "c" / "splits.json").read_text())["train"] == [egobody3m_sequence_id("train", 0, 1)]
    assert egobody3m_sequence_id("train", 0, 1) != egobody3m_sequence_id("train", 0, 0)
    # a second split goes into the same folder and splits file; another image size there is refused
    assert _synth(tmp_path / "a", *args, "--split", "val") == 0
    splits = json.loads((tmp_path / "a" / "splits.json").read_text())
    assert splits["validation"] == [egobody3m_sequence_id("val", 0, 0)] and len(splits["train"]) == 1
    assert _synth(tmp_path / "a", "--sequences", "1", "--frames", "2", "--image-size", "24", "40") == 2
    assert "another rig" in capsys.readouterr().err
    assert _synth(tmp_path / "d", *args, "--split", "unlabeled") == 2
    assert "unlabeled" in capsys.readouterr().err


def test_update_splits_file_rejects_an_id_in_two_lists(tmp_path: Path):
    path = update_splits_file(tmp_path / "splits.json", "train", ["1", "2"])
    update_splits_file(path, "train", ["2", "3"])
    assert json.loads(path.read_text()) == {"train": ["1", "2", "3"], "validation": [], "test": []}
    with pytest.raises(ValueError, match="already listed"):
        update_splits_file(path, "test", ["3"])
    with pytest.raises(ValueError, match="official split"):
        update_splits_file(path, "val", ["4"])


def test_preview_png(tmp_path: Path, capsys):
    path = tmp_path / "preview.png"
    assert main(["synth", "--preview", str(path), "--image-size", "48", "64", "--frames", "4"]) == 0
    assert path.is_file() and path.stat().st_size > 1000
    with Image.open(path) as img:
        assert img.format == "PNG" and img.size[0] > img.size[1]
    assert main(["synth", "--preview", str(path), "--frames", "4", "--frame", "4"]) == 2
    assert "out of range" in capsys.readouterr().err
