"""``epfv2 calibrate egobody3m SEQ_DIR [SEQ_DIR ...] --camera-model fisheye624 --out rig.json``.

EgoBody3M ships no calibration, only 3D joints (world, cm), headset poses and each camera's projected joints
(u, v, depth). This command pools the joints in front of each camera over the given sequences (headset frame, metres;
the sequences must share one rig, checked from their depth labels), fits one static camera per camera (intrinsics and
``headset_from_camera``, :func:`epfv2_zoo.geometry.calibration.fit_camera`), measures it on frames it did not see
(``--folds`` contiguous blocks of each sequence's frames), and writes:

* the rig file (``.json`` / ``.yaml``, the format of :mod:`epfv2_zoo.geometry.rig`);
* ``<out>.report.json`` beside it (:mod:`epfv2_zoo.geometry.calibration_report`): per camera the model, training and
  held-out median / p90 px, inliers, points, the optimiser's starts, points past the lens field with the reason;
* ``<out>.<camera>.residuals.png`` per camera (:mod:`epfv2_zoo.geometry.calibration_plot`).

``--camera-model auto`` fits every family and keeps, per camera, the best held-out one (fewer parameters on a tie),
saying why. It prints the table of errors; progress goes to stderr. ``--model`` is the old spelling of
``--camera-model`` (kept, with a notice).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from epfv2_zoo.commands.flags import add_deprecated, add_quiet

#: Dataset formats this command reads.
FORMATS = ("egobody3m",)
AUTO = "auto"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("format", choices=FORMATS, help="dataset format of the sequence folders")
    parser.add_argument("seq_dirs", nargs="+", metavar="SEQ_DIR",
                        help="sequence folders (frameNNNN.json files), all recorded with the same rig")
    parser.add_argument("--camera-model", dest="camera_model", default=AUTO,
                        help="camera model to fit: pinhole, kannala_brandt, fisheye624, double_sphere, or auto (every "
                             "family, the best held-out one per camera; default)")
    add_deprecated(parser, "--model", "--camera-model", dest="camera_model")
    parser.add_argument("--out", required=True, help="rig file to write (.json, .yaml or .yml)")
    parser.add_argument("--name", default="egobody3m", help="rig name written to the file (default egobody3m)")
    parser.add_argument("--starts", type=int, default=4, help="initial candidates refined per fit (default 4)")
    parser.add_argument("--folds", type=int, default=5,
                        help="held-out folds: contiguous blocks of each sequence's frames (default 5)")
    parser.add_argument("--no-plots", action="store_true", help="skip the residual PNGs")
    add_quiet(parser, help="no progress lines on stderr")


def _sequences(seq_dirs: list[str]):
    """``[(name, frames)]`` per sequence folder; ``ValueError`` when one is given twice."""
    from epfv2_zoo.data.egobody3m_meta import read_sequence

    seen: dict[Path, str] = {}
    out = []
    for d in seq_dirs:
        key = Path(d).resolve()
        if key in seen:
            raise ValueError(f"sequence folder {d} is given twice (as {seen[key]}): its frames would be both fitted "
                             "and held out")
        seen[key] = d
        out.append((d, read_sequence(d)))
    return out


def _camera_data(sequences, cam: int, num_folds: int):
    """One camera's points (N, 3), pixels (N, 2), depths (N,), fold (N,) of every point, and ``{seq: (pts, px, d)}``."""
    import torch

    from epfv2_zoo.data.egobody3m_meta import camera_correspondences
    from epfv2_zoo.geometry.calibration_heldout import contiguous_folds

    folds_per_seq = contiguous_folds([len(frames) for _, frames in sequences], num_folds)
    points, pixels, depths, folds, per_seq = [], [], [], [], {}
    for (name, frames), frame_folds in zip(sequences, folds_per_seq):
        parts = [camera_correspondences([f], cam) for f in frames]
        for (p, _, _), fold in zip(parts, frame_folds):
            folds.append(torch.full((p.shape[0],), fold, dtype=torch.long))
        per_seq[name] = tuple(torch.cat([part[i] for part in parts]) for i in range(3))
        for i, out in enumerate((points, pixels, depths)):
            out.append(per_seq[name][i])
    return torch.cat(points), torch.cat(pixels), torch.cat(depths), torch.cat(folds), per_seq


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.data.egobody3m_meta import EGOBODY3M_CAMERA_NAMES, EGOBODY3M_IMAGE_SIZES
    from epfv2_zoo.geometry.calibration import FitConfig
    from epfv2_zoo.geometry.calibration_auto import calibrate_camera, fittable_models
    from epfv2_zoo.geometry.calibration_plot import plot_residuals
    from epfv2_zoo.geometry.calibration_report import (
        CameraResult,
        outside_reason,
        per_sequence_medians,
        report_path,
        starts_note,
        table,
        write_report,
    )
    from epfv2_zoo.geometry.calibration_sequences import check_shared_rig
    from epfv2_zoo.geometry.rig import Rig

    def progress(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    known = fittable_models()
    if args.camera_model != AUTO and args.camera_model not in known:
        raise ValueError(f"--camera-model must be one of {known} or {AUTO!r}, got {args.camera_model!r}")
    if args.starts < 1:
        raise ValueError(f"--starts must be >= 1, got {args.starts}")
    models = known if args.camera_model == AUTO else [args.camera_model]
    out = Path(args.out)
    sequences = _sequences(args.seq_dirs)
    progress(f"read {sum(len(f) for _, f in sequences)} frames from {len(sequences)} sequence(s)")
    config = FitConfig(num_starts=args.starts, exact_rms_px=0.01)
    start = time.perf_counter()
    results = []
    for cam, cam_name in enumerate(EGOBODY3M_CAMERA_NAMES):
        points, pixels, depths, folds, per_seq = _camera_data(sequences, cam, args.folds)
        check_shared_rig(cam_name, list(per_seq), [v[0] for v in per_seq.values()], [v[2] for v in per_seq.values()])
        width, height = EGOBODY3M_IMAGE_SIZES[cam]
        progress(f"{cam_name}: fitting {', '.join(models)} to {points.shape[0]} points ({width}x{height})")
        try:
            cal = calibrate_camera(points, pixels, depths, folds, width, height, models, config,
                                   progress=lambda line, c=cam_name: progress(f"{c}: {line}"))
        except ValueError as e:
            raise ValueError(f"{cam_name}: {e}") from None
        medians = per_sequence_medians(cal.fit, {n: (v[0], v[1]) for n, v in per_seq.items()})
        plot = None if args.no_plots else f"{out.stem}.{cam_name}.residuals.png"
        results.append(CameraResult(cam_name, cal, medians, plot))
    seconds = time.perf_counter() - start

    Rig(name=args.name, cameras=tuple(r.fit.to_camera_spec(r.name) for r in results)).save(out)
    header = {"rig": out.name, "name": args.name, "format": args.format, "camera_model": args.camera_model,
              "sequences": [n for n, _ in sequences], "frames": sum(len(f) for _, f in sequences),
              "folds": args.folds, "starts": args.starts}
    write_report(report_path(out), header, results)
    for r in results:
        if r.residual_plot is not None:
            title = (f"{r.name} ({r.fit.width}x{r.fit.height}), {r.fit.model}: held-out median "
                     f"{r.heldout.median_px:.3g} px, p90 {r.heldout.p90_px:.3g} px over {r.heldout.num_inside} of "
                     f"{r.heldout.num_points} points ({r.heldout.num_folds} folds)")
            plot_residuals(out.with_name(r.residual_plot), title, r.fit.width, r.fit.height, r.heldout.residuals,
                           r.fit.report)
    print(table(results))
    for r in results:
        if r.calibration.choice is not None:
            print(f"{r.name}: chose {r.fit.model}: {r.calibration.choice.reason}")
        if r.fit.report.outside_angles_deg is not None:
            print(f"{r.name}: {outside_reason(r)}")
        if not r.fit.report.starts_agree:
            print(f"{r.name}: {starts_note(r)}")
    print(f"fitted {len(results)} cameras in {seconds:.1f} s")
    print(f"wrote {out}, {report_path(out)}" + ("" if args.no_plots else f" and {len(results)} residual plots"))
    return 0
