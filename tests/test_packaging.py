"""A real install: the wheel carries everything the package reads at run time, and an installed (non-editable) copy
works from outside the checkout: load the bundled weights, stream a frame, run a packaged recipe, the demo and track.

The wheel is built from a copy of the source tree without run outputs (what a clean clone holds) with pip, no build
isolation (the venv's setuptools; nothing is downloaded). The installed copy is the unpacked wheel on ``PYTHONPATH``
of a fresh interpreter whose working directory is outside the checkout; the test checks that every module it
imported came from there, not from the editable checkout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SKIP = {".git", ".venv", "runs", "build", "dist", "demo_outputs", "__pycache__", ".pytest_cache", "lightning_logs"}

pytestmark = pytest.mark.slow


#: Source folders the wheel carries, and where they land in it (pyproject's package-dir mapping).
PACKAGED = {"epfv2_zoo": "epfv2_zoo", "recipes": "epfv2_zoo/recipes/files", "model_cards": "epfv2_zoo/model_cards"}


def _package_files(root: Path) -> set[str]:
    """Files a wheel must carry, by their path in the wheel: everything in the packaged folders but caches."""
    return {f"{dest}/{p.relative_to(root / src).as_posix()}" for src, dest in PACKAGED.items()
            for p in (root / src).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc" and not p.name.startswith(".")}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    src = tmp_path_factory.mktemp("src") / "epfv2_zoo_src"
    shutil.copytree(REPO, src, ignore=lambda d, names: [n for n in names if n in SKIP or n.endswith(".egg-info")])
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           "-w", str(out), str(src)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (whl,) = out.glob("epfv2_zoo-*.whl")
    return whl


def test_the_wheel_carries_every_package_file(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = {n for n in z.namelist() if n.startswith("epfv2_zoo/")}
        metadata = next(z.read(n).decode() for n in z.namelist() if n.endswith(".dist-info/METADATA"))
    expected = _package_files(REPO)
    assert expected - names == set(), "missing from the wheel"
    # what load, publish, demo and the recipes read, named explicitly
    for needed in ("epfv2_zoo/model_cards/template.md", "epfv2_zoo/model_cards/epfv2-small.synth.yaml",
                   "epfv2_zoo/weights/epfv2-small.synth/model.safetensors",
                   "epfv2_zoo/weights/epfv2-small.synth/config.json", "epfv2_zoo/weights/epfv2-small.synth/rig.json",
                   "epfv2_zoo/weights/epfv2-small.synth/README.md", "epfv2_zoo/recipes/files/synthetic_small.yaml",
                   "epfv2_zoo/recipes/files/README.md", "epfv2_zoo/geometry/example_rig.yaml"):
        assert needed in names, needed
    # run-time imports are declared dependencies
    for dist in ("jinja2", "huggingface-hub", "lightning", "timm", "torchmetrics", "pytorch-kinematics", "tqdm"):
        assert f"Requires-Dist: {dist}" in metadata, dist


def test_an_installed_copy_works_from_outside_the_checkout(wheel, tmp_path):
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(site)
    work = tmp_path / "work"
    work.mkdir()
    script = textwrap.dedent(f"""
        import json, sys
        import torch
        import epfv2_zoo
        from epfv2_zoo.cli import main

        site = {str(site)!r}
        model = epfv2_zoo.load("epfv2-small.synth")
        tracker = model.stream()
        h, w = model.cfg.image_size
        out = tracker.step(torch.full((4, 1, h, w), 0.5), torch.eye(4))
        assert out.joints_headset.shape == (1, 26, 3) and torch.isfinite(out.joints_headset).all()
        codes = {{
            "fit": main(["fit", "--config", "synthetic_tiny", "--trainer.fast_dev_run", "true",
                         "--trainer.default_root_dir", "fit", "--data.init_args.config.train_sequences", "1",
                         "--data.init_args.config.sequence_length", "8"]),
            "demo": main(["demo", "--sequences", "1", "--gif-frames", "2", "--out", "demo"]),
            "synth": main(["synth", "--out", "rec", "--format", "frames", "--frames", "5", "--split", "test", "--quiet"]),
        }}
        import pathlib
        seq = next(p for p in pathlib.Path("rec").iterdir() if p.is_dir())
        codes["track"] = main(["track", str(seq), "--rig", "rec/rig.json", "--poses", str(seq / "poses.json"),
                               "--out", "track.npz", "--quiet"])
        outside = sorted(m.__file__ for n, m in list(sys.modules.items())
                         if n.startswith("epfv2_zoo") and getattr(m, "__file__", None)
                         and not m.__file__.startswith(site))
        print(json.dumps({{"codes": codes, "outside": outside, "source": model.hub_info.source}}))
    """)
    env = {k: v for k, v in os.environ.items() if not k.startswith("EPFV2")}
    env.update(PYTHONPATH=str(site), HF_HUB_OFFLINE="1", HF_HUB_CACHE=str(tmp_path / "hf-cache"), MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-c", script], cwd=work, env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["outside"] == [] and result["source"] == "bundled"
    assert result["codes"] == {"fit": 0, "demo": 0, "synth": 0, "track": 0}, proc.stderr[-4000:]
    assert (work / "demo" / "demo.png").is_file() and (work / "demo" / "report.json").is_file()
    assert (work / "track.npz").is_file()
