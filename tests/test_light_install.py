"""`pip install epfv2_zoo` without extras: a model loads, streams and steps with the train / export / viz stacks
unimportable, and the first use of a missing extra is one line naming the `pip install` to run.

The check runs in a fresh interpreter whose ``sys.meta_path`` answers every extra's module (``epfv2_zoo.errors.EXTRAS``
plus Lightning's own packages) with ``ModuleNotFoundError``, as for an install without them. The finder hands out a
spec whose loader fails rather than failing the lookup, so a library that only probes
(``importlib.util.find_spec``, as torch._dynamo does for onnx) sees a module it cannot import.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent('''
    import contextlib, importlib.abc, importlib.util, io, json, sys

    from epfv2_zoo.errors import EXTRAS

    BLOCKED = {*EXTRAS, "pytorch_lightning", "lightning_fabric", "tensorboardX"}
    asked = set()

    class NotInstalled(importlib.abc.MetaPathFinder, importlib.abc.Loader):
        def find_spec(self, name, path=None, target=None):
            top = name.partition(".")[0]
            if top in BLOCKED:
                asked.add(top)
                return importlib.util.spec_from_loader(name, self)

        def create_module(self, spec):
            raise ModuleNotFoundError(f"No module named {spec.name!r}", name=spec.name)

        def exec_module(self, module):
            pass

    sys.meta_path.insert(0, NotInstalled())

    import torch
    from epfv2_zoo import load

    model = load("epfv2-small.synth")
    rig = model.default_rig
    tracker = model.stream(rig)
    out = tracker.step(torch.rand(rig.num_views, rig.channels, *model.cfg.image_size), torch.eye(4))
    joints = out.joints_headset
    result = {"joints": list(joints.shape), "finite": bool(torch.isfinite(joints).all()),
              "imported": sorted(BLOCKED & {m.partition(".")[0] for m in sys.modules}), "probed": sorted(asked)}

    from epfv2_zoo.errors import MissingExtraError
    from epfv2_zoo.export import export_onnx
    try:
        export_onnx(model, "unused.onnx", "stream")
    except MissingExtraError as err:
        result["export"] = str(err)

    from epfv2_zoo.cli import main
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr):
        result["fit_rc"] = main(["fit", "--config", "synthetic_small"])
    result["fit"] = stderr.getvalue()
    print(json.dumps(result))
''')


@pytest.fixture(scope="module")
def light() -> dict:
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "CUDA_VISIBLE_DEVICES": "", "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, "-c", SCRIPT], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_load_stream_and_step_without_the_extras(light):
    assert light["joints"][0] == 1 and light["joints"][-1] == 3 and light["finite"]
    assert light["imported"] == []


def test_a_missing_extra_is_one_line_naming_its_pip_install(light):
    assert light["export"] == "onnx is not installed; it comes with the export extra: pip install 'epfv2_zoo[export]'"
    assert light["fit_rc"] == 2
    lines = light["fit"].strip().splitlines()
    assert len(lines) == 1 and "pip install 'epfv2_zoo[train]'" in lines[0], light["fit"]
