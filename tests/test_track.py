"""``epfv2 track`` end to end on recordings written by ``epfv2 synth``: the tracked joints equal the batch forward of
the same frames; every kind of bad input is refused before any work, naming the file; the pose-file formats."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from epfv2_zoo.cli import main
from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.geometry.rig import Rig
from epfv2_zoo.geometry.rotations import matrix_to_quaternion
from epfv2_zoo.hub import load
from epfv2_zoo.tracking import TrackOutput, open_recording, read_poses, track, write_pose_csv
from epfv2_zoo.tracking.run import model_rig, read_frame

FRAMES = 12  # longer than the small model's 8-frame window: the KV cache slides
#: The weights these tests track with (the small bundled model: fast; `epfv2 track`'s default is tested in test_cli).
SMALL = "epfv2-small.synth"


@pytest.fixture(scope="module")
def model():
    return load(SMALL)


def _synth(out: Path, layout: str) -> Path:
    assert main(["synth", "--out", str(out), "--format", layout, "--frames", str(FRAMES), "--image-size", "64", "96",
                 "--split", "test", "--quiet"]) == 0
    return next(p for p in out.iterdir() if p.is_dir())


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A 12-frame recording in the frame layout (the bundled model's rig at its input size)."""
    return _synth(tmp_path_factory.mktemp("frames"), "frames")


def _batch_forward(model, recording) -> torch.Tensor:
    plans, rig = model_rig(model, recording)
    images = torch.stack([read_frame(recording, t, plans) for t in range(recording.num_frames)])[None]
    batch = EgoBatch(images=images, rig=rig.to_batch(1), world_from_headset=recording.world_from_headset[None].float())
    with torch.no_grad():
        return model(batch).joints_headset[0]


def test_tracked_joints_equal_the_batch_forward(model, recording, tmp_path, capsys):
    out, js = tmp_path / "p.npz", tmp_path / "p.json"
    assert main(["track", "--model", SMALL, str(recording), "--rig", str(recording.parent / "rig.json"), "--poses",
                 str(recording / "poses.json"), "--out", str(out), "--json", str(js), "--viz", str(tmp_path / "viz"),
                 "--viz-frames", "3", "--quiet", "--device", "cpu"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    result = TrackOutput.load(out)
    rec = open_recording(recording, recording.parent / "rig.json", recording / "poses.json")
    expected = _batch_forward(model, rec)
    np.testing.assert_allclose(result.joints_headset, expected.numpy(), atol=1e-5)
    assert result.frames == [f"{t:04d}" for t in range(FRAMES)] and list(result.frame_indices) == list(range(FRAMES))
    # world frame = the input poses applied to the headset-frame joints
    world = np.einsum("tab,tjb->tja", result.world_from_headset[:, :3, :3], result.joints_headset) + \
        result.world_from_headset[:, None, :3, 3]
    np.testing.assert_allclose(result.joints_world, world, atol=1e-4)
    assert result.joint_rotations.shape == (FRAMES, 26, 3, 3) and result.cholesky.shape == (FRAMES, 26, 3, 3)
    assert (result.joint_std > 0).all() and len(result.joint_names) == 26
    doc = json.loads(js.read_text())
    assert doc["format"] == "epfv2_zoo.track/1" and doc["units"] == "m" and len(doc["frames"]) == FRAMES
    np.testing.assert_allclose(doc["frames"][5]["joints_headset"], result.joints_headset[5], atol=1e-5)
    assert (tmp_path / "viz" / "overlay.gif").is_file() and (tmp_path / "viz" / "trajectory.png").is_file()
    with Image.open(tmp_path / "viz" / "overlay.gif") as gif:
        assert gif.n_frames == 3


def test_compiled_tracking_equals_the_batch_forward(model, recording):
    rec = open_recording(recording, recording.parent / "rig.json", recording / "poses.json")
    result = track(model, rec, progress=False, compile="eager")  # dynamo's capture; inductor: test_compiled_stream
    np.testing.assert_allclose(result.joints_headset, _batch_forward(model, rec).numpy(), atol=1e-5)


def test_the_egobody3m_layout_takes_its_poses_from_the_frame_files(model, tmp_path, recording):
    seq = _synth(tmp_path / "eb", "egobody3m")
    rec = open_recording(seq, tmp_path / "eb" / "rig.json", layout="egobody3m")
    frames_rec = open_recording(recording, recording.parent / "rig.json", recording / "poses.json")
    torch.testing.assert_close(rec.world_from_headset, frames_rec.world_from_headset, atol=1e-5, rtol=0)
    result = track(model, rec, progress=False)
    np.testing.assert_allclose(result.joints_headset, _batch_forward(model, rec).numpy(), atol=1e-5)
    assert list(result.frame_indices) == list(range(FRAMES))


def test_csv_poses_by_frame_and_by_time(recording, tmp_path):
    rec = open_recording(recording, recording.parent / "rig.json", recording / "poses.json")
    by_frame = write_pose_csv(tmp_path / "poses.csv", rec.frames, rec.world_from_headset)
    torch.testing.assert_close(read_poses(by_frame, rec.frames), rec.world_from_headset, atol=1e-6, rtol=0)
    # a runtime's timestamped poses at twice the frame rate, frames named by time: interpolated back exactly at the
    # samples, and between them on the slerp / lerp path
    times = {f: 1000 + 33 * int(f) for f in rec.frames}
    stamps = tmp_path / "stamps.csv"
    with open(stamps, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("frame", "timestamp"))
        w.writerows(times.items())
    timed = tmp_path / "timed.csv"
    q = matrix_to_quaternion(rec.world_from_headset[:, :3, :3])
    with open(timed, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("timestamp", "tx", "ty", "tz", "qw", "qx", "qy", "qz"))
        for t, f_name in enumerate(rec.frames):
            w.writerow((times[f_name], *rec.world_from_headset[t, :3, 3].tolist(), *q[t].tolist()))
    got = read_poses(timed, rec.frames, frame_timestamps=stamps)
    torch.testing.assert_close(got, rec.world_from_headset, atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="outside the poses' time range"):
        read_poses(timed, ["late"], frame_timestamps=_stamps(tmp_path, {"late": 99999}))
    with pytest.raises(ValueError, match="frame names are not timestamps"):
        read_poses(timed, ["left", "right"])


def _stamps(tmp_path: Path, times: dict) -> Path:
    path = tmp_path / "late.csv"
    path.write_text("frame,timestamp\n" + "".join(f"{k},{v}\n" for k, v in times.items()))
    return path


def test_openxr_device_poses_are_turned_into_the_headset_frame(recording, tmp_path):
    rec = open_recording(recording, recording.parent / "rig.json", recording / "poses.json")
    device_from_headset = torch.diag(torch.tensor([-1.0, 1.0, -1.0, 1.0], dtype=torch.float64))
    openxr = {f: (p @ device_from_headset.inverse()).tolist() for f, p in zip(rec.frames, rec.world_from_headset)}
    (tmp_path / "xr.json").write_text(json.dumps(openxr))
    got = read_poses(tmp_path / "xr.json", rec.frames, pose_frame="openxr")
    torch.testing.assert_close(got, rec.world_from_headset, atol=1e-9, rtol=0)


def _copy(recording: Path, tmp_path: Path) -> tuple[Path, Path, Path]:
    dst = tmp_path / "rec" / recording.name
    shutil.copytree(recording, dst)
    shutil.copy(recording.parent / "rig.json", tmp_path / "rec" / "rig.json")
    return dst, tmp_path / "rec" / "rig.json", dst / "poses.json"


def test_bad_input_is_refused_before_any_work_naming_the_file(recording, tmp_path, capsys):
    seq, rig, poses = _copy(recording, tmp_path)

    def refused(*extra, rig_file=rig, poses_file=poses) -> str:
        code = main(["track", "--model", SMALL, str(seq), "--rig", str(rig_file), "--poses", str(poses_file), "--quiet",
                     *extra])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1 and not (seq / "predictions.npz").exists(), err
        return err

    three = Rig.load(rig)
    three = Rig(name="three", cameras=three.cameras[:3], channels=three.channels)
    three.save(tmp_path / "three.json")
    assert "rig lists 3 cameras" in refused(rig_file=tmp_path / "three.json")
    data = json.loads(poses.read_text())
    del data["0007"]
    (tmp_path / "missing.json").write_text(json.dumps(data))
    assert "1 of 12 frames have no pose (0007)" in refused(poses_file=tmp_path / "missing.json")
    data = json.loads(poses.read_text())
    data["0003"][0][0] = 2.0
    (tmp_path / "scaled.json").write_text(json.dumps(data))
    assert "not a rigid transform" in refused(poses_file=tmp_path / "scaled.json")
    assert "--out must end in .npz" in refused("--out", str(tmp_path / "p.csv"))
    assert "missing poses file" in refused(poses_file=tmp_path / "nope.json")
    Image.new("L", (48, 32)).save(seq / "0004_cam2.jpg")
    err = refused()
    assert "0004_cam2.jpg is 48x32" in err and "mixed image sizes" in err
    (seq / "0004_cam2.jpg").write_bytes(b"not a jpeg")
    err = refused()
    assert "cannot read image file" in err and "0004_cam2.jpg" in err
    (seq / "0004_cam2.jpg").unlink()
    assert "no image of camera(s) [2]" in refused()


def test_tracking_through_an_exported_file_equals_the_torch_tracker(model, recording, tmp_path, capsys):
    from epfv2_zoo.export.onnx_export import export_onnx
    from epfv2_zoo.models.registry import create_model

    rig, poses = str(recording.parent / "rig.json"), str(recording / "poses.json")
    reference = _batch_forward(model, open_recording(recording, rig, poses)).numpy()
    stream = export_onnx(model, tmp_path / "stream.onnx", "stream").path
    encoder = export_onnx(model, tmp_path / "encoder.onnx", "encoder").path
    decoder = export_onnx(model, tmp_path / "decoder.onnx", "decoder").path
    for extra in (["--onnx", str(stream)], ["--onnx", str(decoder), "--encoder", str(encoder)]):
        out = tmp_path / "p.npz"
        assert main(["track", "--model", SMALL, str(recording), "--rig", rig, "--poses", poses, "--out", str(out),
                     "--quiet", *extra]) == 0
        result = TrackOutput.load(out)
        np.testing.assert_allclose(result.joints_headset, reference, atol=1e-4)
        assert result.cholesky.shape == (FRAMES, 26, 3, 3) and result.joint_rotations is None  # not a graph output
    capsys.readouterr()
    other = export_onnx(create_model("epfv2-small").eval(), tmp_path / "other.onnx", "stream",
                        rig=model.default_rig).path
    assert main(["track", "--model", SMALL, str(recording), "--rig", rig, "--poses", poses, "--onnx", str(other),
                 "--quiet"]) == 2
    assert "exported from other weights" in capsys.readouterr().err
    assert main(["track", "--model", SMALL, str(recording), "--rig", rig, "--poses", poses, "--onnx",
                 str(tmp_path / "no.onnx"), "--quiet"]) == 2
    assert "no ONNX file at" in capsys.readouterr().err
    with pytest.raises(ValueError, match="compile= is for the torch tracker"):
        track(model, open_recording(recording, rig, poses), progress=False, compile="eager", onnx=stream)
