"""Visualisation: overlays, 3D skeletons, uncertainty ellipses, summary panels, GIFs, prediction file, CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from matplotlib.collections import LineCollection
from matplotlib.patches import Ellipse
from PIL import Image, ImageSequence

from epfv2_zoo.body import EGO4VIEW_SKELETON, EGOBODY3M_SKELETON
from epfv2_zoo.cli import main
from epfv2_zoo.data.batch import EgoBatch
from epfv2_zoo.geometry.rig import Rig, project_to_views
from epfv2_zoo.models.epfv2 import EPFv2Output
from epfv2_zoo.viz import (
    FrameData,
    Predictions,
    covariance_from,
    draw_skeleton_3d,
    draw_uncertainty,
    draw_view_uncertainty,
    draw_views,
    ellipse_axes,
    load_predictions,
    predictions_from_model,
    project_covariance_to_views,
    render_sequence,
    save_figure,
    save_predictions,
    summary_panel,
)
from epfv2_zoo.viz import sequence as sequence_module
from epfv2_zoo.viz.skeleton3d import to_display
from epfv2_zoo.viz.style import bones, figure_to_array
from epfv2_zoo.viz.uncertainty import plane_covariance, uncertainty_alpha

SK = EGOBODY3M_SKELETON
J = SK.num_joints
W, H = 80, 60
RIG_PATH = Path(__file__).resolve().parents[1] / "epfv2_zoo" / "geometry" / "example_rig.yaml"


def _by_gid(ax, gid):
    return [a for a in ax.get_children() if a.get_gid() == gid]


def _segments(ax, gid) -> int:
    (lines,) = [c for c in _by_gid(ax, gid) if isinstance(c, LineCollection)]
    return len(lines.get_segments())


@pytest.fixture(scope="module")
def rig():
    return Rig.load(RIG_PATH).resized(W, H).to_batch(1, dtype=torch.float64)


@pytest.fixture(scope="module")
def clip(rig) -> Predictions:
    """3 frames of the EgoBody3M rest pose in the headset frame (headset 8 cm above, 10 cm in front of the
    base of the skull), ground truth with noise and a noisier prediction, leg covariances larger."""
    gen = torch.Generator().manual_seed(0)
    rest = SK.rest_positions()
    pose = rest - rest[0] - torch.tensor([0.0, 0.08, -0.1], dtype=torch.float64)
    gt = pose[None].repeat(3, 1, 1) + 0.02 * torch.randn(3, J, 3, generator=gen, dtype=torch.float64)
    pred = gt + 0.03 * torch.randn(3, J, 3, generator=gen, dtype=torch.float64)
    sd = torch.linspace(0.01, 0.08, J, dtype=torch.float64)
    chol = torch.diag_embed(sd[None, :, None].expand(3, J, 3).clone())
    chol[..., 1, 0] = 0.005  # a correlated (tilted) ellipse
    px, ok = project_to_views(rig, pred[None])
    gpx, gok = project_to_views(rig, gt[None])
    images = torch.rand(3, 2, 1, H, W, generator=gen)
    return Predictions(skeleton="egobody3m", pred_headset=pred, images=images, pred_2d=px[0], pred_2d_valid=ok[0],
                       gt_headset=gt, gt_2d=gpx[0], gt_2d_valid=gok[0], cholesky=chol)


def _visible_bones(valid: np.ndarray) -> int:
    return sum(bool(valid[p] and valid[c]) for p, c in bones(SK))


# ----------------------------------------------------------------------------- overlays
def test_draw_views_counts_visible_bones_and_joints(clip):
    f = clip.frame(0)
    assert f.pred_2d_valid.any() and not f.pred_2d_valid.all()  # some joints out of view: masking is exercised
    fig = draw_views(f.images, f.pred_2d, f.pred_2d_valid, f.gt_2d, f.gt_2d_valid, skeleton=SK, titles=["L", "R"])
    assert len(fig.axes) == 2
    for v, ax in enumerate(fig.axes):
        assert _segments(ax, "pred_bones") == _visible_bones(f.pred_2d_valid[v])
        assert _segments(ax, "gt_bones") == _visible_bones(f.gt_2d_valid[v])
        (dots,) = _by_gid(ax, "pred_joints")
        assert len(dots.get_offsets()) == f.pred_2d_valid[v].sum()
        assert ax.get_xlim() == (-0.5, W - 0.5) and ax.get_ylim() == (H - 0.5, -0.5)  # image rows go down
        assert len(ax.images) == 1
    assert [ax.get_title() for ax in fig.axes] == ["L", "R"]


def test_draw_views_rgb_grid_and_errors():
    gen = np.random.default_rng(0)
    pts = gen.uniform(0, 40, size=(5, 16, 2))
    fig = draw_views(gen.uniform(size=(5, 3, 30, 40)), pts, skeleton="ego4view", ncols=3)
    assert len(fig.axes) == 5  # 2 x 3 grid, the empty cell removed
    assert fig.axes[0].images[0].get_array().shape == (30, 40, 3)
    assert _segments(fig.axes[0], "pred_bones") == EGO4VIEW_SKELETON.num_joints - 1
    assert not _by_gid(fig.axes[0], "gt_bones")
    with pytest.raises(ValueError, match="views"):
        draw_views(np.zeros((2, 1, 30, 40)), pts, skeleton="ego4view")
    with pytest.raises(ValueError, match="joints|shape"):
        draw_views(np.zeros((5, 1, 30, 40)), pts, skeleton=SK)
    with pytest.raises(ValueError, match="non-finite"):
        draw_views(np.zeros((5, 1, 30, 40)), np.full((5, 16, 2), np.nan), skeleton="ego4view")


# ----------------------------------------------------------------------------- 3D
def test_draw_skeleton_3d_mapping_aspect_and_headset(clip):
    pred, gt = clip.pred_headset[0], clip.gt_headset[0]
    fig = draw_skeleton_3d(pred, gt, skeleton=SK)
    (ax,) = fig.axes
    figure_to_array(fig)  # 3D collections hold their projected 2D segments only once drawn
    assert _segments(ax, "pred_bones") == J - 1 and _segments(ax, "gt_bones") == J - 1
    assert _by_gid(ax, "headset_frustum") and len([a for a in ax.lines if "headset_axis" in a.get_gid()]) == 3
    # display = (z, x, y): y (up) is matplotlib's vertical axis; head above the feet
    assert np.allclose(to_display(np.array([[1.0, 2.0, 3.0]])), [[3.0, 1.0, 2.0]])
    head, foot = to_display(pred[SK.index("b_head")]), to_display(pred[SK.index("b_l_subtalar")])
    assert head[2] > foot[2] + 1.0
    ranges = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    assert np.allclose(ranges, ranges[0])  # equal aspect
    assert ranges[0] >= np.ptp(pred[:, 1])  # the body's height fits
    assert all("(m)" in s for s in (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()))
    world = draw_skeleton_3d(pred, None, skeleton=SK, frame="world").axes[0]
    assert not _by_gid(world, "headset_frustum") and not _by_gid(world, "gt_bones")
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 1.6, 0.0]
    posed = draw_skeleton_3d(pred, None, skeleton=SK, frame="world", world_from_headset=pose).axes[0]
    assert _by_gid(posed, "headset_frustum")
    with pytest.raises(ValueError, match="frame"):
        draw_skeleton_3d(pred, skeleton=SK, frame="camera")


# ----------------------------------------------------------------------------- uncertainty
def test_ellipse_axes_closed_form():
    major, minor, angle = ellipse_axes(np.diag([4.0, 1.0]), n_sigma=2.0)
    assert np.isclose(major, 8.0) and np.isclose(minor, 4.0) and np.isclose(abs(angle) % 180.0, 0.0)
    r = np.array([[np.cos(np.pi / 6), -np.sin(np.pi / 6)], [np.sin(np.pi / 6), np.cos(np.pi / 6)]])
    major, minor, angle = ellipse_axes(r @ np.diag([9.0, 1.0]) @ r.T)
    assert np.isclose(major, 6.0) and np.isclose(minor, 2.0) and np.isclose(angle % 180.0, 30.0)
    with pytest.raises(ValueError, match="semi-definite"):
        ellipse_axes(np.diag([1.0, -1.0]))


def test_covariance_from_and_planes():
    gen = np.random.default_rng(1)
    chol = np.tril(gen.normal(size=(4, 3, 3)))
    sigma = covariance_from(chol=torch.as_tensor(chol))
    assert np.allclose(sigma, chol @ chol.transpose(0, 2, 1))
    assert np.allclose(covariance_from(cov=sigma), sigma)
    assert np.allclose(plane_covariance(sigma, "zy"), sigma[:, [2, 1]][:, :, [2, 1]])
    with pytest.raises(ValueError, match="exactly one"):
        covariance_from()
    with pytest.raises(ValueError, match="symmetric"):
        covariance_from(cov=np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]]))
    with pytest.raises(ValueError, match="plane"):
        plane_covariance(sigma, "yz")


def test_ellipses_grow_and_fade_with_covariance(clip):
    pred = clip.pred_headset[0]
    sd = np.full(J, 0.02)
    sd[SK.index("b_l_wrist")] = 0.08  # one uncertain joint
    fig = draw_uncertainty(pred, np.eye(3) * (sd**2)[:, None, None], gt=clip.gt_headset[0], skeleton=SK, plane="xy")
    ax = fig.axes[0]
    one = [p for p in ax.patches if isinstance(p, Ellipse) and p.get_gid() == "ellipse_1sigma"]
    two = [p for p in ax.patches if p.get_gid() == "ellipse_2sigma"]
    assert len(one) == len(two) == J
    widths = np.array([e.width for e in one])
    alphas = np.array([e.get_alpha() for e in one])
    w = SK.index("b_l_wrist")
    assert np.allclose(widths, 2 * sd) and np.allclose([e.width for e in two], 4 * sd)
    assert alphas[w] < alphas[0]  # larger ellipse, more transparent
    assert np.allclose(one[w].center, pred[w, [0, 1]])
    assert _segments(ax, "pred_bones") == J - 1 and _segments(ax, "gt_bones") == J - 1
    assert np.all(np.diff(uncertainty_alpha([0.0, 0.01, 0.1, 1.0], scale=0.05)) < 0)
    top = draw_uncertainty(pred, chol=clip.cholesky[0], skeleton=SK, plane="xz", n_sigmas=(1,)).axes[0]
    assert len(top.patches) == J and top.xaxis_inverted()


def test_projected_covariance_matches_finite_differences(rig, clip):
    pred = clip.pred_headset[0]
    sigma = covariance_from(chol=clip.cholesky[0])
    px, valid, cov_px = project_covariance_to_views(rig, pred, sigma)
    assert px.shape == (2, J, 2) and valid.shape == (2, J) and cov_px.shape == (2, J, 2, 2)
    assert np.allclose(px.numpy(), clip.pred_2d[0]) and np.array_equal(valid.numpy(), clip.pred_2d_valid[0])
    eps = 1e-6
    base = torch.as_tensor(pred)
    jac = np.zeros((2, J, 2, 3))
    for k in range(3):
        d = torch.zeros(3, dtype=torch.float64)
        d[k] = eps
        hi = project_to_views(rig, (base + d)[None])[0][0]
        lo = project_to_views(rig, (base - d)[None])[0][0]
        jac[..., k] = ((hi - lo) / (2 * eps)).numpy()
    expected = jac @ sigma[None] @ jac.transpose(0, 1, 3, 2)
    ok = valid.numpy()
    assert np.allclose(cov_px.numpy()[ok], expected[ok], rtol=1e-5, atol=1e-6)
    f = clip.frame(0)
    fig = draw_view_uncertainty(f.images[0], px[0], cov_px[0], valid[0], f.gt_2d[0], f.gt_2d_valid[0], skeleton=SK)
    assert len(fig.axes[0].patches) == 2 * int(valid[0].sum())
    with pytest.raises(ValueError, match="sample"):
        project_covariance_to_views(rig, pred, sigma, sample=1)


# ----------------------------------------------------------------------------- panels, files, sequences
def test_summary_panel_axes_and_png(clip, tmp_path):
    fig = summary_panel(clip.frame(1))
    assert len(fig.axes) == 2 + 1 + 2  # views + 3D + two uncertainty planes
    assert fig._suptitle.get_text() == "frame 1"
    path = save_figure(fig, tmp_path / "sub" / "summary.png", dpi=50)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as img:
        assert img.size == (round(fig.get_figwidth() * 50), round(fig.get_figheight() * 50))
        assert np.asarray(img.convert("L")).std() > 10  # not blank
    bare = FrameData(skeleton="egobody3m", pred_headset=clip.pred_headset[0])
    assert len(summary_panel(bare).axes) == 1


def test_render_sequence_gif_frames_and_mp4_error(clip, tmp_path, monkeypatch):
    gen = np.random.default_rng(2)
    frames = [gen.integers(0, 255, size=(40, 50, 3), dtype=np.uint8) for _ in range(3)]
    frames.append(gen.uniform(size=(20, 25, 3)))  # float, other size: resized
    out = render_sequence(frames, tmp_path / "seq.gif", fps=10)
    with Image.open(out) as gif:
        assert gif.size == (50, 40)
        assert sum(1 for _ in ImageSequence.Iterator(gif)) == 4
        assert gif.info["duration"] == 100
    monkeypatch.setattr(sequence_module.shutil, "which", lambda name: None)
    with pytest.raises(RuntimeError, match=r"ffmpeg.*\.gif"):
        render_sequence(frames, tmp_path / "seq.mp4")
    with pytest.raises(ValueError, match=".gif or .mp4"):
        render_sequence(frames, tmp_path / "seq.avi")
    with pytest.raises(ValueError, match="at least one"):
        render_sequence([], tmp_path / "seq.gif")


def test_prediction_file_round_trip(clip, tmp_path):
    path = save_predictions(tmp_path / "p.npz", clip)
    back = load_predictions(path)
    assert back.skeleton == "egobody3m" and back.num_frames == 3
    for key in ("pred_headset", "pred_2d", "gt_headset", "gt_2d", "cholesky"):
        assert np.array_equal(getattr(back, key), getattr(clip, key)), key
    for key in ("pred_2d_valid", "gt_2d_valid"):
        assert getattr(back, key).dtype == np.bool_ and np.array_equal(getattr(back, key), getattr(clip, key))
    assert np.abs(back.images - clip.images).max() <= 0.5 / 255 + 1e-6  # stored as uint8
    minimal = load_predictions(save_predictions(tmp_path / "m.npz", skeleton="ego4view",
                                                pred_headset=np.zeros((2, 16, 3)), pred_2d=np.zeros((2, 1, 16, 2))))
    assert minimal.images is None and minimal.pred_2d_valid.all() and minimal.pred_2d_valid.shape == (2, 1, 16)
    np.savez(tmp_path / "bad.npz", format_version=1, skeleton="egobody3m", pred_headset=clip.pred_headset, pred=1)
    with pytest.raises(ValueError, match="unknown keys"):
        load_predictions(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="pred_2d"):
        Predictions(skeleton="egobody3m", pred_headset=clip.pred_headset, pred_2d=clip.pred_2d[:, :, :5])
    with pytest.raises(ValueError, match="out of range"):
        clip.frame(3)


def test_predictions_from_model(rig, clip):
    t = clip.num_frames
    batch = EgoBatch(images=torch.as_tensor(clip.images)[None], rig=rig,
                     joints_headset=torch.as_tensor(clip.gt_headset)[None], joints_2d=torch.as_tensor(clip.gt_2d)[None],
                     visibility=torch.as_tensor(clip.gt_2d_valid)[None])
    pred = torch.as_tensor(clip.pred_headset)[None]
    out = EPFv2Output(proposal=pred, joints_headset=pred, cholesky=torch.as_tensor(clip.cholesky)[None])
    p = predictions_from_model(batch, out, "egobody3m")
    assert p.num_frames == t
    assert np.allclose(p.pred_2d, clip.pred_2d) and np.array_equal(p.pred_2d_valid, clip.pred_2d_valid)
    assert np.allclose(p.gt_headset, clip.gt_headset) and np.allclose(p.cholesky, clip.cholesky)


def test_cli_viz_writes_pngs_and_gif(clip, tmp_path, capsys):
    pred = save_predictions(tmp_path / "pred.npz", clip)
    out = tmp_path / "out"
    assert main(["viz", "--predictions", str(pred), "--out", str(out), "--video", "gif", "--dpi", "40"]) == 0
    pngs = sorted(out.glob("frame_*.png"))
    assert [p.name for p in pngs] == ["frame_0000.png", "frame_0001.png", "frame_0002.png"]
    with Image.open(out / "sequence.gif") as gif:
        assert sum(1 for _ in ImageSequence.Iterator(gif)) == 3
    with Image.open(pngs[0]) as png:
        assert gif.size == png.size
    captured = capsys.readouterr()
    assert str(out / "sequence.gif") in captured.out and "viz: " in captured.err  # the panels' progress bar
    assert main(["viz", "--predictions", str(pred), "--out", str(tmp_path / "one"), "--frame", "2", "--dpi", "40",
                 "--quiet"]) == 0
    assert [p.name for p in (tmp_path / "one").iterdir()] == ["summary.png"]
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out.strip() == str(tmp_path / "one" / "summary.png")  # --quiet: no bar
    assert main(["viz", "--predictions", str(tmp_path / "missing.npz"), "--out", str(out)]) == 2
    assert "no prediction file" in capsys.readouterr().err


def test_figure_to_array_shape():
    fig = draw_skeleton_3d(SK.rest_positions(), skeleton=SK)
    fig.set_dpi(20)
    arr = figure_to_array(fig)
    assert arr.dtype == np.uint8 and arr.shape == (round(4.5 * 20), round(4.5 * 20), 3)
