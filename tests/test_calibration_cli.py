"""`epfv2 calibrate` on the real EgoBody3M sample: the FISHEYE624 rig, its report and residual pictures, the goals
(held-out median <= 1 px and p90 <= 3 px per camera), the old `--model` spelling, bad input, determinism, several
sequences (and sequences of different rigs), the training reader on the fitted rig, and an ONNX export with it."""

from __future__ import annotations

import contextlib
import io
import json
import math
import shutil
from pathlib import Path

import pytest
import torch

from epfv2_zoo.cli import main
from epfv2_zoo.geometry.rig import Rig, project_to_views
from epfv2_zoo.geometry.rotations import axis_angle_to_matrix
from epfv2_zoo.geometry.transforms import apply_transform, invert_transform, make_transform

CAMERAS = ("cam0", "cam1", "cam2", "cam3")
REPORT_KEYS = {"model", "median_px", "p90_px", "heldout_median_px", "heldout_p90_px", "inliers", "points"}


@pytest.fixture(scope="module")
def calibrated(egobody3m_sample_dir_session: Path, tmp_path_factory) -> tuple[Path, str]:
    """The issue's command, run once: ``(rig path, printed output)``."""
    out = tmp_path_factory.mktemp("calibrated") / "rig.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["calibrate", "egobody3m", str(egobody3m_sample_dir_session), "--camera-model", "fisheye624",
                     "--out", str(out), "--quiet"])
    assert code == 0
    return out, buf.getvalue()


def test_fisheye624_rig_report_and_goals(calibrated) -> None:
    out, printed = calibrated
    rig = Rig.load(out)
    assert rig.camera_names == CAMERAS and all(c.model == "fisheye624" for c in rig.cameras)
    assert [(c.width, c.height) for c in rig.cameras] == [(636, 480), (1280, 1024), (1280, 1024), (636, 480)]
    report = json.loads((out.parent / "rig.report.json").read_text())
    assert report["rig"] == "rig.json" and report["folds"] == 5 and report["frames"] == 20
    for name in CAMERAS:
        cam = report["cameras"][name]
        assert REPORT_KEYS <= set(cam) and cam["model"] == "fisheye624"
        assert cam["heldout_median_px"] <= 1.0 and cam["heldout_p90_px"] <= 3.0, (name, cam)
        assert cam["median_px"] <= cam["heldout_median_px"] + 1e-3
        assert cam["inliers"] == cam["inside"] and cam["heldout_folds"] == 5
        png = out.parent / cam["residual_plot"]
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [report["cameras"][n]["points"] for n in CAMERAS] == [400, 317, 317, 400]
    # cam2: a quarter of its labels lie past its lens polynomial's fold; the report says so, with the measurement.
    outside = report["cameras"]["cam2"]["outside"]
    assert outside["points"] == 80 and outside["formula_median_px"] < 0.01 and outside["on_sensor"] == 37
    assert 82.0 < outside["inside_max_angle_deg"] < outside["angles_deg"][0] and "folds back" in outside["reason"]
    assert all(report["cameras"][n]["outside"] is None for n in ("cam0", "cam1", "cam3"))
    starts = report["cameras"]["cam0"]["starts"]
    assert len(starts["results"]) == 4 and starts["agree"] == all(
        s["max_diff_px"] is not None and s["max_diff_px"] <= starts["agreement_px"] for s in starts["results"])
    assert "held-out median" in printed and "cam2: 80 of 317 points lie" in printed and "fitted 4 cameras in" in printed


def test_training_reader_accepts_the_fisheye624_rig(calibrated, egobody3m_sample_dir_session: Path,
                                                    tmp_path: Path) -> None:
    """The EgoBody3M loader on the fitted rig: its resized rig projects the joints onto the shipped 2D labels."""
    from epfv2_zoo.data.egobody3m import EgoBody3MConfig, EgoBody3MDataset
    from PIL import Image

    seq = tmp_path / "data" / egobody3m_sample_dir_session.name
    seq.mkdir(parents=True)
    for p in sorted(egobody3m_sample_dir_session.glob("frame*.json")):
        shutil.copyfile(p, seq / p.name)
        for k, (w, h) in enumerate([(636, 480), (1280, 1024), (1280, 1024), (636, 480)]):
            Image.new("L", (w, h), 128).save(seq / f"{p.stem}_cam{k}.jpg")
    ds = EgoBody3MDataset(EgoBody3MConfig(root=str(tmp_path / "data"), rig_file=str(calibrated[0]),
                                          sequences=[seq.name], clip_len=4, image_size=(96, 128)))
    b = ds[0]
    assert b.rig.model_names == ("fisheye624",)
    pixels, valid = project_to_views(b.rig.to(dtype=torch.float64), b.joints_headset.double())
    seen = valid & b.visibility
    scale = 128 / 1280  # the largest image shrinks most: 1 native px = 0.1 px here
    assert seen.sum() > 100
    assert float((pixels - b.joints_2d.double()).norm(dim=-1)[seen].max()) < 0.01 * scale + 1e-3


def test_model_exports_to_onnx_with_the_fisheye624_rig(calibrated, tiny_model_and_rig, tmp_path: Path) -> None:
    from epfv2_zoo.export import check_export, export_onnx

    model, _ = tiny_model_and_rig()
    with torch.no_grad():
        model.refine_head.mlp.layers[-1].weight.normal_(0, 0.05)  # every output depends on the inputs
    fitted = Rig.load(calibrated[0])
    rig = Rig("egobody3m_sides", (fitted.cameras[0], fitted.cameras[3])).resized(80, 64)
    exported = export_onnx(model, tmp_path / "f624.onnx", "clip", frames=2, rig=rig)
    assert exported.view_models == ("fisheye624", "fisheye624")
    report = check_export(model, exported, batch_size=2)
    assert report.passed, report.summary()


def _run(capsys, *args: str) -> tuple[int, str, str]:
    code = main(["calibrate", "egobody3m", *args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


QUICK = ("--camera-model", "kannala_brandt", "--folds", "2", "--starts", "1", "--no-plots", "--quiet")


def test_old_model_flag_bad_input_and_determinism(egobody3m_sample_dir: Path, tmp_path: Path, capsys) -> None:
    seq = str(egobody3m_sample_dir)
    code, out, err = _run(capsys, seq, "--model", "kannala_brandt", "--folds", "2", "--starts", "1", "--no-plots",
                          "--out", str(tmp_path / "a.json"))
    assert code == 0 and "--model is deprecated" in err and "use --camera-model" in err
    assert Rig.load(tmp_path / "a.json").cameras[0].model == "kannala_brandt"
    assert _run(capsys, seq, *QUICK, "--out", str(tmp_path / "b.json"))[0] == 0
    # The same input gives the same rig, to the byte, and the same report (but for the rig file's name).
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    reports = [json.loads((tmp_path / f"{n}.report.json").read_text()) for n in "ab"]
    assert [r.pop("rig") for r in reports] == ["a.json", "b.json"] and reports[0] == reports[1]
    assert not list(tmp_path.glob("*.png"))
    code, _, err = _run(capsys, seq, "--camera-model", "ocam", "--out", str(tmp_path / "x.json"))
    assert code == 2 and "--camera-model must be one of" in err
    code, _, err = _run(capsys, seq, seq, *QUICK, "--out", str(tmp_path / "x.json"))
    assert code == 2 and "is given twice" in err
    code, _, err = _run(capsys, str(tmp_path), *QUICK, "--out", str(tmp_path / "x.json"))
    assert code == 2 and "no frameNNNN.json" in err
    code, _, err = _run(capsys, seq, *QUICK[:2], "--folds", "30", "--out", str(tmp_path / "x.json"))
    assert code == 2 and "fewer than the 30 folds" in err


def _split_sample(sample: Path, root: Path, turn_deg: float = 0.0) -> tuple[Path, Path]:
    """The sample's frames 0-9 and 10-19 as two sequences; ``turn_deg`` turns the second's joints about the headset's
    y axis (as if its headset carried the cameras turned the other way: a different rig)."""
    a, b = root / "seq_a", root / "seq_b"
    a.mkdir(parents=True)
    b.mkdir(parents=True)
    turn = make_transform(axis_angle_to_matrix(torch.tensor([0.0, math.radians(turn_deg), 0.0], dtype=torch.float64)),
                          torch.zeros(3, dtype=torch.float64))
    for i, p in enumerate(sorted(sample.glob("frame*.json"))):
        data = json.loads(p.read_text())
        if i >= 10 and turn_deg:
            wfh = torch.tensor(data["world_from_headset_xf_cm"], dtype=torch.float64)
            joints = torch.tensor(data["joint_positions_world_cm"], dtype=torch.float64)
            moved = apply_transform(wfh @ turn @ invert_transform(wfh), joints)
            data["joint_positions_world_cm"] = moved.tolist()
        (a if i < 10 else b).joinpath(p.name).write_text(json.dumps(data))
    return a, b


def test_several_sequences_and_sequences_of_another_rig(egobody3m_sample_dir: Path, tmp_path: Path, capsys) -> None:
    a, b = _split_sample(egobody3m_sample_dir, tmp_path / "same")
    out = tmp_path / "two.json"
    code, printed, _ = _run(capsys, str(a), str(b), *QUICK, "--out", str(out))
    assert code == 0
    report = json.loads((tmp_path / "two.report.json").read_text())
    assert report["sequences"] == [str(a), str(b)] and report["frames"] == 20
    assert set(report["cameras"]["cam0"]["per_sequence_median_px"]) == {str(a), str(b)}
    a, b = _split_sample(egobody3m_sample_dir, tmp_path / "other", turn_deg=3.0)
    code, _, err = _run(capsys, str(a), str(b), *QUICK, "--out", str(tmp_path / "x.json"))
    assert code == 2 and "cam0: the sequences do not share one rig" in err and "calibrate each rig separately" in err
