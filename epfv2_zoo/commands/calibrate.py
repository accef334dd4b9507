"""``epfv2 calibrate egobody3m SEQ_DIR [SEQ_DIR ...] --model double_sphere --out rig.json``.

EgoBody3M ships no calibration, only 3D joints (world, cm), headset poses and each camera's projected
joints (u, v, depth). This command pools the joints in front of each camera over the given sequences
(headset frame, metres), fits one static camera model per camera (intrinsics and ``headset_from_camera``,
:func:`epfv2_zoo.geometry.calibration.fit_camera`), writes the rig file (``.json`` / ``.yaml``, the format of
:mod:`epfv2_zoo.geometry.rig`) and prints each camera's median and 90th-percentile reprojection error (px).
Progress of the multi-start fit goes to stderr.
"""

from __future__ import annotations

import argparse
import sys


#: Dataset formats this command reads.
FORMATS = ("egobody3m",)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("format", choices=FORMATS, help="dataset format of the sequence folders")
    parser.add_argument("seq_dirs", nargs="+", metavar="SEQ_DIR", help="sequence folders (frameNNNN.json files)")
    parser.add_argument("--model", default="double_sphere",
                        help="camera model to fit (double_sphere, kannala_brandt, pinhole; default double_sphere)")
    parser.add_argument("--out", required=True, help="rig file to write (.json, .yaml or .yml)")
    parser.add_argument("--name", default="egobody3m", help="rig name written to the file (default egobody3m)")
    parser.add_argument("--starts", type=int, default=4, help="initial candidates refined per camera (default 4)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def _table(rows: list[tuple[str, int, float, float, int]]) -> str:
    lines = [f"{'camera':<8}{'points':>8}{'median px':>12}{'p90 px':>10}{'inliers':>9}"]
    lines += [f"{n:<8}{k:>8}{med:>12.2f}{p90:>10.2f}{inl:>9}" for n, k, med, p90, inl in rows]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from epfv2_zoo.data.egobody3m_meta import (
        EGOBODY3M_CAMERA_NAMES,
        EGOBODY3M_IMAGE_SIZES,
        camera_correspondences,
        read_sequence,
    )
    from epfv2_zoo.geometry.calibration import FitConfig, fit_camera
    from epfv2_zoo.geometry.rig import Rig

    def progress(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    frames = [f for d in args.seq_dirs for f in read_sequence(d)]
    progress(f"read {len(frames)} frames from {len(args.seq_dirs)} sequence(s)")
    config = FitConfig(num_starts=args.starts)
    specs, rows = [], []
    for cam, cam_name in enumerate(EGOBODY3M_CAMERA_NAMES):
        points, pixels, depths = camera_correspondences(frames, cam)
        width, height = EGOBODY3M_IMAGE_SIZES[cam]
        progress(f"{cam_name}: fitting {args.model} to {points.shape[0]} points ({width}x{height})")
        try:
            fit = fit_camera(points, pixels, width, height, model=args.model, depths=depths, config=config,
                             progress=lambda line, c=cam_name: progress(f"{c}: {line}"))
        except ValueError as e:
            raise ValueError(f"{cam_name}: {e}") from None
        r = fit.report
        specs.append(fit.to_camera_spec(cam_name))
        rows.append((cam_name, r.num_points, r.median_px, r.p90_px, r.num_inliers))
    Rig(name=args.name, cameras=tuple(specs)).save(args.out)
    print(_table(rows))
    print(f"wrote {args.out}")
    return 0
