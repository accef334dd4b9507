"""A residual picture per calibrated camera (PNG), so a user sees whether the error is noise, an edge-of-lens trend or
bad labels.

Left: the image (``width x height`` px, pixel centres at integers, v down) with every labelled point and its held-out
residual vector (label -> the projection by the fit that did not see its frame), scaled so that the 90th-percentile
vector is visible; points outside the fitted camera's field are red crosses at their labels. Right: held-out error (px,
log scale) against the angle to the optical axis, with the field's edge: a trend with the angle is the lens model,
scatter at one angle is label noise, isolated large errors are bad labels.
"""

from __future__ import annotations

from pathlib import Path

import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from epfv2_zoo.geometry.calibration import FitReport, Residuals

#: The 90th-percentile residual vector is drawn this long, as a fraction of the image width.
ARROW_FRACTION = 0.04
#: Errors below this (px) are drawn at it on the log axis.
FLOOR_PX = 1e-5


def plot_residuals(path: str | Path, title: str, width: int, height: int, heldout: Residuals,
                   report: FitReport) -> None:
    """Write the two-panel PNG (module docstring) of one camera's ``heldout`` residuals to ``path``.

    ``report`` is the full fit's (its field edge, ``inside_max_angle_deg``, is drawn on the right panel).
    """
    fig = Figure(figsize=(13, 5.2))
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.25, 1]})
    inside = heldout.inside
    err = heldout.errors
    vec = heldout.projected - heldout.pixels
    p90 = float(torch.quantile(err[inside], 0.9)) if inside.any() else 0.0
    scale = ARROW_FRACTION * width / p90 if p90 > 0 else 1.0
    uv = heldout.pixels[inside].numpy()
    d = (vec[inside] * scale).numpy()
    left.plot([-0.5, width - 0.5, width - 0.5, -0.5, -0.5], [-0.5, -0.5, height - 0.5, height - 0.5, -0.5], "k-", lw=1)
    left.quiver(uv[:, 0], uv[:, 1], d[:, 0], d[:, 1], angles="xy", scale_units="xy", scale=1.0, color="tab:blue",
                width=0.003)
    left.plot(uv[:, 0], uv[:, 1], ".", color="0.4", ms=2)
    out = heldout.pixels[~inside].numpy()
    if len(out):
        left.plot(out[:, 0], out[:, 1], "x", color="tab:red", ms=5, label=f"outside the field ({len(out)})")
        left.legend(loc="lower left", fontsize=8)
    left.set_aspect("equal")
    left.invert_yaxis()
    left.set_xlabel("u (px)")
    left.set_ylabel("v (px)")
    left.set_title(f"held-out residuals, arrows x{scale:.3g} (p90 {p90:.3g} px)", fontsize=10)

    angles = heldout.angles_deg
    right.semilogy(angles[inside].numpy(), err[inside].clamp_min(FLOOR_PX).numpy(), ".", color="tab:blue", ms=3,
                   label="inside the field")
    if (~inside).any():
        right.semilogy(angles[~inside].numpy(), err[~inside].clamp_min(FLOOR_PX).numpy(), "x", color="tab:red", ms=4,
                       label="outside: the formula past its fold")
    if report.outside_angles_deg is not None:
        right.axvline(report.inside_max_angle_deg, color="k", ls="--", lw=1)
        right.text(report.inside_max_angle_deg, right.get_ylim()[1], " field edge", va="top", fontsize=8)
    right.set_xlabel("angle to the optical axis (deg)")
    right.set_ylabel("held-out error (px)")
    right.legend(loc="upper left", fontsize=8)
    right.grid(True, which="both", alpha=0.3)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(str(path), dpi=90)
