"""Reported metric ids and their units: the names cards, reports and ``epfv2 evaluate`` use.

:meth:`PoseMetrics.compute <epfv2_zoo.metrics.collection.PoseMetrics.compute>` keys are the internal names
(``mpjpe/wrists``, ``uncertainty/coverage_1sigma``, ...). :func:`report_ids` turns them into flat ids without
slashes (``mpjpe_wrists``, ``coverage_1sigma``) and drops what is not a measurement (the chi-square
``*_expected`` constants of the coverage metric). :func:`metric_unit` gives each id's unit.
"""

from __future__ import annotations

from collections.abc import Mapping

#: Expected coverage of a calibrated 3D Gaussian: a property of the chi-square distribution, not of a model.
CONSTANT_SUFFIX = "_expected"


def report_id(key: str) -> str:
    """``mpjpe/wrists`` -> ``mpjpe_wrists``; ``uncertainty/coverage_1sigma`` -> ``coverage_1sigma``."""
    if key.startswith("uncertainty/"):
        key = key[len("uncertainty/"):]
    return key.replace("/", "_")


def report_ids(values: Mapping[str, float]) -> dict[str, float]:
    """PoseMetrics keys -> reported ids (floats), without the constants (module docstring)."""
    return {report_id(k): float(v) for k, v in values.items() if not k.endswith(CONSTANT_SUFFIX)}


def metric_unit(metric_id: str, units: str = "cm") -> str:
    """The unit of a reported id: length ids in ``units`` (MPJVE per frame), fractions, or nats."""
    if metric_id == "mpjve":
        return f"{units}/frame"
    if metric_id.startswith(("mpjpe", "pa_mpjpe")):
        return units
    if metric_id.startswith(("coverage", "pck3d")):
        return "fraction"
    if metric_id == "nll":
        return "nats"
    if metric_id.endswith("_px"):
        return "px"
    raise ValueError(f"unknown metric id {metric_id!r}")


#: Baseline rows measured beside a model (``epfv2 evaluate``, model cards), with what each one is.
BASELINE_ROWS: dict[str, str] = {
    "blank images": "the same model with every pixel set to the clip's mean intensity (headset poses and rig kept): "
                    "what it gets from the headset trajectory alone",
    "another clip's images": "the same model fed another test clip's images: a real scene and body, but not this one",
    "mean training pose": "the mean pose of the training split predicted for every frame, without any input: the "
                          "floor a trained model must beat",
}
