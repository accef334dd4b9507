"""The torch-free runtime: ``OnnxTracker`` on a stream-mode export, and on a split export (encoder and decoder), equals
the torch tracker to 1e-4 over a sequence longer than the window, in a subprocess where importing torch is blocked."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from epfv2_zoo.data.synthetic import SyntheticConfig, SyntheticEgoDataset
from epfv2_zoo.export.onnx_export import export_onnx
from epfv2_zoo.hub import load


@pytest.fixture(scope="module", params=["epfv2-small.synth", "epfv2-mnv4s.synth"])
def exported(request, tmp_path_factory):
    """Both bundled EPFv2 weights: the small model and the zoo's default (MobileNetV4-S at 128x160)."""
    model = load(request.param)
    root = tmp_path_factory.mktemp("runtime")
    path = export_onnx(model, root / "small_stream.onnx", "stream").path
    for mode in ("encoder", "decoder"):
        export_onnx(model, root / f"small_{mode}.onnx", mode)
    frames = model.cfg.decoder.window + 4
    cfg = SyntheticConfig(image_size=tuple(model.cfg.image_size), clip_len=frames, stride=frames,
                          sequence_length=frames, test_sequences=1)
    seq = SyntheticEgoDataset(cfg, "test").sequence(0)
    tracker = model.stream()
    outs = [tracker.step(seq.images[0, t], seq.world_from_headset[0, t]) for t in range(frames)]
    np.savez(root / "reference.npz", images=seq.images[0].numpy(), poses=seq.world_from_headset[0].numpy(),
             **{k: torch.stack([getattr(o, k) for o in outs]).numpy()
                for k in ("joints_headset", "joints_world", "proposal", "cholesky")})
    return model, path, root


def test_onnx_tracker_equals_the_torch_tracker_without_torch(exported):
    model, path, root = exported
    script = textwrap.dedent(f"""
        import json, sys
        sys.modules["torch"] = None          # importing torch now raises ImportError
        import numpy as np
        from epfv2_zoo.runtime import OnnxTracker

        ref = np.load({str(root / "reference.npz")!r})
        tracker = OnnxTracker({str(path)!r})
        worst = {{}}
        for t in range(ref["images"].shape[0]):
            out = tracker.step(ref["images"][t], ref["poses"][t])
            for k in ("joints_headset", "joints_world", "proposal", "cholesky"):
                worst[k] = max(worst.get(k, 0.0), float(np.abs(getattr(out, k) - ref[k][t]).max()))
        first = tracker.step(ref["images"][0], ref["poses"][0])
        tracker.reset()
        again = tracker.step(ref["images"][0], ref["poses"][0])
        worst["reset"] = float(np.abs(again.joints_headset - ref["joints_headset"][0]).max())
        heavy = sorted(m for m in ("torch", "timm", "lightning") if sys.modules.get(m) is not None)
        print(json.dumps({{"worst": worst, "frames": tracker.frames_seen, "heavy": heavy,
                          "history_matters": float(np.abs(first.joints_headset - ref["joints_headset"][0]).max())}}))
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    result = json.loads(res.stdout.strip().splitlines()[-1])
    assert result["heavy"] == [] and result["frames"] == 1
    assert max(result["worst"].values()) <= 1e-4, result["worst"]
    assert result["history_matters"] > 1e-4  # the KV cache is really kept between steps (reset clears it)


def test_split_export_runs_without_torch_and_equals_the_torch_tracker(exported):
    _, _, root = exported
    script = textwrap.dedent(f"""
        import json, sys
        sys.modules["torch"] = None          # importing torch now raises ImportError
        import numpy as np
        from epfv2_zoo.runtime import OnnxEncoder, OnnxTracker

        ref = np.load({str(root / "reference.npz")!r})
        encoder = OnnxEncoder({str(root / "small_encoder.onnx")!r})
        both = OnnxTracker({str(root / "small_decoder.onnx")!r}, encoder=encoder)  # images in
        decoder = OnnxTracker({str(root / "small_decoder.onnx")!r})                # features in (an engine elsewhere)
        worst = {{}}
        for t in range(ref["images"].shape[0]):
            outs = [both.step(ref["images"][t], ref["poses"][t]),
                    decoder.step(features=encoder(ref["images"][t]), world_from_headset=ref["poses"][t])]
            for k in ("joints_headset", "joints_world", "proposal", "cholesky"):
                worst[k] = max([worst.get(k, 0.0)] + [float(np.abs(getattr(o, k) - ref[k][t]).max()) for o in outs])
        heavy = sorted(m for m in ("torch", "timm", "lightning") if sys.modules.get(m) is not None)
        print(json.dumps({{"worst": worst, "frames": [both.frames_seen, decoder.frames_seen], "heavy": heavy,
                          "features": list(encoder.feature_shape)}}))
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    result = json.loads(res.stdout.strip().splitlines()[-1])
    frames = np.load(root / "reference.npz")["images"].shape[0]
    assert result["heavy"] == [] and result["frames"] == [frames, frames]
    assert max(result["worst"].values()) <= 1e-4, result["worst"]


def test_split_runtime_refuses_what_does_not_fit(exported, tmp_path):
    from epfv2_zoo.export.onnx_export import export_onnx
    from epfv2_zoo.models.registry import create_model
    from epfv2_zoo.runtime import OnnxEncoder, OnnxTracker

    model, stream, root = exported
    h, w = model.cfg.image_size
    images, pose = np.full((4, 1, h, w), 0.5, np.float32), np.eye(4)
    encoder = OnnxEncoder(root / "small_encoder.onnx")
    features = encoder(images)
    decoder = OnnxTracker(root / "small_decoder.onnx")
    with pytest.raises(ValueError, match=r"pass step\(features=...\) from your encoder"):
        decoder.step(images, pose)
    with pytest.raises(ValueError, match=r"features must be \(B, V, L, C\)"):
        decoder.step(features=features[:, :3], world_from_headset=pose)
    with pytest.raises(ValueError, match="NaN or inf"):
        decoder.step(features=np.full_like(features, np.nan), world_from_headset=pose)
    with pytest.raises(ValueError, match="not both"):
        OnnxTracker(root / "small_decoder.onnx", encoder=encoder).step(images, pose, features=features)
    with pytest.raises(ValueError, match="takes no features="):
        OnnxTracker(stream).step(images, pose, features=features)
    with pytest.raises(ValueError, match="in \\[0, 1\\]"):
        encoder(images * 255)
    with pytest.raises(ValueError, match="not an epfv2 encoder export"):
        OnnxEncoder(stream)
    with pytest.raises(FileNotFoundError, match="no ONNX file at"):
        OnnxTracker(root / "small_decoder.onnx", encoder=root / "missing_encoder.onnx")
    assert decoder.frames_seen == 0  # no refused frame moved the state
    with pytest.raises(ValueError, match="same batch_size"):
        OnnxTracker(root / "small_decoder.onnx", encoder=encoder, batch_size=2)
    with pytest.raises(ValueError, match="pass this frame's images"):
        OnnxTracker(stream).step(world_from_headset=pose)
    # several streams: each row of a batch-3 step is what one stream alone gives
    three = OnnxTracker(root / "small_decoder.onnx", encoder=root / "small_encoder.onnx", batch_size=3)
    frames = np.stack([images, images * 0.5, images * 0.25])
    batched = three.step(frames, np.stack([pose] * 3)).joints_headset
    alone = OnnxTracker(root / "small_decoder.onnx", encoder=encoder).step(frames[1], pose).joints_headset
    assert batched.shape == (3, 26, 3) and np.abs(batched[1] - alone[0]).max() <= 1e-5
    assert np.abs(batched[0] - batched[2]).max() > 1e-4
    # an encoder of other weights (same architecture, so the features fit) is refused by the fingerprint
    other = export_onnx(create_model("epfv2-small").eval(), tmp_path / "other_encoder.onnx", "encoder",
                        rig=model.default_rig).path
    with pytest.raises(ValueError, match="exported from different weights"):
        OnnxTracker(root / "small_decoder.onnx", encoder=other)


def test_runtime_refuses_bad_input(exported, tmp_path):
    from epfv2_zoo.runtime import OnnxTracker

    model, path, _ = exported
    tracker = OnnxTracker(path)
    h, w = model.cfg.image_size
    with pytest.raises(ValueError, match="in \\[0, 1\\]"):
        tracker.step(np.full((4, 1, h, w), 255.0, np.float32), np.eye(4))
    with pytest.raises(ValueError, match="images must be"):
        tracker.step(np.zeros((3, 1, h, w), np.float32), np.eye(4))
    with pytest.raises(ValueError, match="pass world_from_headset"):
        tracker.step(np.zeros((4, 1, h, w), np.float32))
    # the pose is checked as the torch tracker checks it: shape, finite, rigid (a scaled pose is refused)
    frame = np.full((4, 1, h, w), 0.5, np.float32)
    with pytest.raises(ValueError, match="not a rigid transform"):
        tracker.step(frame, np.diag([2.0, 2.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="non-finite"):
        tracker.step(frame, np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="world_from_headset"):
        tracker.step(frame, np.eye(3))
    with pytest.raises(ValueError, match="not a rigid transform"):
        model.stream().step(torch.from_numpy(frame), torch.diag(torch.tensor([2.0, 2.0, 2.0, 1.0])))
    # a file that is not ONNX is one clear error, not onnxruntime's protobuf traceback
    (tmp_path / "not.onnx").write_text("hello")
    with pytest.raises(ValueError, match="not an ONNX model"):
        OnnxTracker(tmp_path / "not.onnx")
    # another calibration of the same layout as a rig file; a layout the graph was not exported for is refused
    rig = json.loads(json.dumps(model.default_rig.to_dict()))
    (tmp_path / "rig.json").write_text(json.dumps(rig))
    OnnxTracker(path, rig=tmp_path / "rig.json").step(np.full((4, 1, h, w), 0.5, np.float32), np.eye(4))
    rig["cameras"][0]["model"] = "pinhole"
    with pytest.raises(ValueError, match="exported for 'double_sphere'"):
        OnnxTracker(path, rig=rig)
