"""Held-out errors of a camera fit (k-fold over frames) and the choice of camera model by them.

A fit's own error says how well it explains the points it was fitted to; a model with more parameters always
explains them better. The error on frames the fit did not see says how well it will project the next frame's joints,
which is what training needs. :func:`contiguous_folds` splits each sequence's frames into ``k`` contiguous blocks
(neighbouring frames are near-duplicates: interleaved folds would leak), :func:`cross_validate` fits on ``k - 1`` and
measures the held-out block, for each block in turn. :func:`choose_model` keeps, per camera, the model with the
lowest held-out 90th-percentile error, fewer parameters on a tie.

Errors are pixels (pixel centres at integers); points ``(N, 3)`` headset frame, metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from epfv2_zoo.geometry.calibration import FitConfig, Residuals, error_stats, fit_camera
from epfv2_zoo.geometry.cameras import get_camera_model

Tensor = torch.Tensor

#: Two held-out p90 errors tie when they differ by at most TIE_PX + TIE_FRACTION of the smaller.
TIE_PX = 0.05
TIE_FRACTION = 0.05


def contiguous_folds(frames_per_sequence: Sequence[int], num_folds: int) -> list[list[int]]:
    """Fold index of every frame, per sequence: each sequence's frames in ``num_folds`` contiguous blocks.

    Block sizes differ by at most one frame (``numpy.array_split``); fold ``f`` holds block ``f`` of every sequence.
    Raises ``ValueError`` when a sequence has fewer frames than folds (a fold would miss it).
    """
    if num_folds < 2:
        raise ValueError(f"held-out errors need at least 2 folds, got {num_folds}")
    out = []
    for i, n in enumerate(frames_per_sequence):
        if n < num_folds:
            raise ValueError(f"sequence {i} has {n} frames, fewer than the {num_folds} folds; use fewer folds")
        out.append([f for f, block in enumerate(np.array_split(np.arange(n), num_folds)) for _ in block])
    return out


@dataclass(frozen=True)
class HeldOut:
    """Every point's residual under the fit that did not see its fold (``residuals``, in the input order).

    ``median_px`` / ``p90_px`` over the held-out points the fold's camera projects (``num_inside`` of
    ``num_points``); ``formula_p90_px``: the 90th percentile over all points with the model's formula past its fold
    (what :func:`choose_model` compares: how well the family reproduces labels it did not see).
    """

    num_folds: int
    residuals: Residuals
    median_px: float
    p90_px: float
    formula_median_px: float
    formula_p90_px: float

    @property
    def num_points(self) -> int:
        return int(self.residuals.inside.numel())

    @property
    def num_inside(self) -> int:
        return int(self.residuals.inside.sum())


def _cat_residuals(parts: list[tuple[Tensor, Residuals]], n: int) -> Residuals:
    """Residuals of ``n`` points from per-fold parts ``(indices (M,), Residuals of M points)``, in index order."""
    fields = {}
    for name in ("pixels", "projected", "inside", "errors", "angles_deg"):
        first = getattr(parts[0][1], name)
        out = torch.empty((n, *first.shape[1:]), dtype=first.dtype)
        for index, res in parts:
            out[index] = getattr(res, name)
        fields[name] = out
    return Residuals(**fields)


def cross_validate(points: Tensor, pixels: Tensor, depths: Tensor | None, folds: Tensor, width: int, height: int,
                   model: str, config: FitConfig | None = None,
                   progress: Callable[[str], None] | None = None) -> HeldOut:
    """Held-out residuals of ``model``: fold ``f``'s points measured by the fit to all other folds.

    ``points (N, 3)`` m, ``pixels (N, 2)`` px, optional camera-frame ``depths (N,)`` m (all > 0: the caller keeps the
    points in front), ``folds (N,)`` long fold index of every point. Each fold's fit is :func:`fit_camera` in full
    (its own initialisation and starts), so nothing of the held-out frames enters it.
    """
    folds = torch.as_tensor(folds)
    ids = sorted(int(f) for f in folds.unique())
    if len(ids) < 2:
        raise ValueError(f"cross_validate needs points in at least 2 folds, got folds {ids}")
    parts = []
    for f in ids:
        test = folds == f
        train = ~test
        fit = fit_camera(points[train], pixels[train], width, height, model=model,
                         depths=None if depths is None else depths[train], config=config)
        res = fit.residuals(points[test], pixels[test])
        parts.append((torch.nonzero(test).squeeze(-1), res))
        if progress is not None:
            median, p90, _ = error_stats(res.errors[res.inside])
            progress(f"{model}: fold {f + 1}/{len(ids)}: held-out median {median:.3f} px, p90 {p90:.3f} px "
                     f"({int(res.inside.sum())}/{res.inside.numel()} points inside the field)")
    res = _cat_residuals(parts, points.shape[0])
    median, p90, _ = error_stats(res.errors[res.inside])
    formula_median, formula_p90, _ = error_stats(res.errors)
    return HeldOut(num_folds=len(ids), residuals=res, median_px=median, p90_px=p90, formula_median_px=formula_median,
                   formula_p90_px=formula_p90)


@dataclass(frozen=True)
class Choice:
    """The model :func:`choose_model` kept and one line saying why."""

    model: str
    reason: str


def _ties(a: float, b: float) -> bool:
    return abs(a - b) <= TIE_PX + TIE_FRACTION * min(a, b)


def choose_model(heldout: dict[str, HeldOut]) -> Choice:
    """The model with the lowest held-out ``formula_p90_px``; of those tying with it, the one with fewest parameters.

    The formula's error counts every held-out point, also those past a model's field edge, so a model cannot win by
    declaring the hard points outside its field.
    """
    if not heldout:
        raise ValueError("choose_model needs at least one fitted model")
    score = {m: h.formula_p90_px if math.isfinite(h.formula_p90_px) else math.inf for m, h in heldout.items()}
    params = {m: get_camera_model(m).num_params() for m in score}
    best = min(score, key=lambda m: (score[m], params[m]))
    tied = [m for m in score if m == best or _ties(score[m], score[best])]
    chosen = min(tied, key=lambda m: (params[m], score[m]))
    others = ", ".join(f"{m} {score[m]:.3g}" for m in sorted(score, key=score.get) if m != chosen)
    line = (f"held-out p90 {score[chosen]:.3g} px over all held-out points (the formula past a field edge included)"
            + (f" vs {others}" if others else ""))
    bigger = [m for m in tied if params[m] > params[chosen]]
    if bigger:
        line += (f"; ties {', '.join(f'{m} ({score[m]:.3g} px, {params[m]} parameters)' for m in bigger)} within "
                 f"{TIE_PX} px + {TIE_FRACTION:.0%}: fewer parameters ({params[chosen]})")
    return Choice(model=chosen, reason=line)

