"""Rerun recordings, tested without a viewer: write one, read it back with Rerun's own reader (``rerun.chunk``),
check the entity paths, the frame count, and that the logged 3D points are the predictions (world frame).

rerun-sdk is in the dev extras. Without it the tests skip, except under CI (``CI`` set), where they fail: CI must
test the recordings."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest
import torch

from epfv2_zoo.cli import main
from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.hub import load

try:
    import rerun  # noqa: F401
except ImportError:
    if os.environ.get("CI"):
        raise ImportError("rerun-sdk (the viz and dev extras) is not installed: CI must test the Rerun recordings")
    pytest.skip("rerun-sdk (the viz extra) is not installed", allow_module_level=True)

from epfv2_zoo.viz.rerun_log import ellipsoids, read_rrd, sequence_from_batch, write_rrd  # noqa: E402

FRAMES = 6
CAMERAS = ("cam0", "cam1", "cam2", "cam3")


@pytest.fixture(scope="module")
def run():
    model = load("epfv2-small-synth")
    cfg = SyntheticConfig(image_size=tuple(model.cfg.image_size), clip_len=FRAMES, stride=FRAMES,
                          sequence_length=FRAMES, test_sequences=1)
    dataset = SyntheticEgoDataset(cfg, "test")
    seq = dataset.sequence(0)
    with torch.no_grad():
        out = model(seq)
    return model, dataset, seq, out


def _by_frame(columns: dict, key: str) -> list:
    order = np.argsort(columns["frame"])
    return [columns[key][i] for i in order]


def test_a_recording_reads_back_with_the_predictions(run, tmp_path):
    model, dataset, seq, out = run
    path = write_rrd(tmp_path / "seq.rrd", sequence_from_batch(seq, dataset.rig, out, "egobody3m"))
    data = read_rrd(path)
    expected = {"/world/headset", "/world/headset_path", "/world/prediction", "/world/prediction/bones",
                "/world/prediction/uncertainty", "/world/ground_truth", "/world/ground_truth/bones",
                "/metrics/mpjpe", "/metrics/mpjpe/wrists"}
    expected |= {f"/world/headset/{c}" for c in CAMERAS}
    expected |= {f"/cameras/{c}/{k}" for c in CAMERAS for k in ("image", "prediction", "ground_truth")}
    assert expected <= set(data), sorted(expected - set(data))
    pred = data["/world/prediction"]
    assert sorted(pred["frame"]) == list(range(FRAMES)) and len(data["/cameras/cam2/image"]["frame"]) == FRAMES
    np.testing.assert_allclose(pred["time"], np.arange(FRAMES) / 30, atol=1e-9)  # the time timeline (30 fps)
    logged = np.asarray(_by_frame(pred, "Points3D:positions"), dtype=np.float64)
    np.testing.assert_allclose(logged, out.joints_world[0].double().numpy(), atol=1e-5)
    mpjpe = np.asarray(_by_frame(data["/metrics/mpjpe"], "Scalars:scalars")).ravel()
    per_frame = 100 * (out.joints_headset[0] - seq.joints_headset[0]).norm(dim=-1).mean(-1).numpy()
    np.testing.assert_allclose(mpjpe, per_frame, atol=1e-4)


def test_uncertainty_ellipsoids_are_the_covariance():
    rng = np.random.default_rng(0)
    chol = np.tril(rng.normal(size=(26, 3, 3))) * 0.02
    pose = np.eye(4)
    q = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    pose[:3, :3] = q if np.linalg.det(q) > 0 else -q  # a rotation
    half, rot = ellipsoids(pose, chol)
    rebuilt = (rot * half[:, None, :] ** 2) @ np.swapaxes(rot, -1, -2)
    cov_world = pose[:3, :3] @ (chol @ np.swapaxes(chol, -1, -2)) @ pose[:3, :3].T
    np.testing.assert_allclose(rebuilt, cov_world, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)


def test_track_viz_and_synth_write_recordings(run, tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "rec"), "--format", "frames", "--frames", str(FRAMES),
                 "--image-size", "64", "96", "--split", "test", "--quiet"]) == 0
    seq_dir = next(p for p in (tmp_path / "rec").iterdir() if p.is_dir())
    assert main(["track", str(seq_dir), "--model", "epfv2-small.synth", "--rig", str(tmp_path / "rec" / "rig.json"),
                 "--poses", str(seq_dir / "poses.json"), "--rerun", str(tmp_path / "track.rrd"), "--quiet"]) == 0
    tracked = read_rrd(tmp_path / "track.rrd")
    assert sorted(tracked["/world/prediction"]["frame"]) == list(range(FRAMES))
    assert len(tracked["/cameras/cam0/image"]["frame"]) == FRAMES and "/world/prediction/uncertainty" in tracked
    assert main(["synth", "--rerun", str(tmp_path / "synth.rrd"), "--frames", "4", "--image-size", "48", "64"]) == 0
    synth = read_rrd(tmp_path / "synth.rrd")
    assert "/world/ground_truth" in synth and "/world/prediction" not in synth
    assert sorted(synth["/cameras/cam3/ground_truth"]["frame"]) == [0, 1, 2, 3]
    assert main(["viz", "--model", "epfv2-small-synth", "--frames", "3", "--frame", "1", "--dpi", "30",
                 "--out", str(tmp_path / "v"), "--rerun", str(tmp_path / "viz.rrd")]) == 0
    assert sorted(read_rrd(tmp_path / "viz.rrd")["/world/prediction"]["frame"]) == [0, 1, 2]


def test_without_rerun_the_option_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun now fails, as without the extra
    code = main(["synth", "--rerun", str(tmp_path / "x.rrd"), "--frames", "2"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "pip install 'epfv2_zoo[viz]'" in err
