"""``model.stream(rig, compile=...)``: one graph for every frame, the eager step's outputs and errors.

The fast tests compile with dynamo's ``eager`` backend (graph capture, guards and the tracker's plumbing, without
code generation, which takes about a minute on a 2-core CPU); the inductor test is marked ``large``
(``pytest -m large tests/test_compiled_stream.py``).
"""

from __future__ import annotations

import pytest
import torch

from epfv2_zoo.export.inputs import synthetic_clip

FRAMES = 7  # past the tiny model's window of 4


@pytest.fixture(scope="module")
def clip_and_trackers(tiny_model_and_rig):
    model, rig = tiny_model_and_rig()
    h, w = model.cfg.image_size
    clip = synthetic_clip(rig, 1, FRAMES, h, w)
    return model, clip, model.stream(rig), model.stream(rig, compile="eager")


def _run(tracker, clip, frames=FRAMES):
    tracker.reset()
    return [tracker.step(*clip.frame(t)) for t in range(frames)]


def test_compiled_tracker_equals_eager_past_the_window_without_recompiling(clip_and_trackers):
    model, clip, eager, compiled = clip_and_trackers
    compiled.reset()
    compiled.step(*clip.frame(0))  # compiles
    got = []
    with torch.compiler.set_stance("fail_on_recompile"):  # every later frame (a full cache included) reuses it,
        for t in range(1, FRAMES):
            compiled._compiled_kinds.clear()  # with dynamo's guards evaluated (the tracker skips them once warm)
            got.append(compiled.step(*clip.frame(t)))
        compiled.reset()
        compiled._compiled_kinds.clear()
        compiled.step(*clip.frame(0))
    want = _run(eager, clip)[1:]
    assert compiled.frames_seen == 1
    for g, e in zip(got, want):
        for name in ("joints_headset", "proposal", "cholesky", "joints_world"):
            torch.testing.assert_close(getattr(g, name), getattr(e, name), atol=1e-5, rtol=0)


def test_compiled_tracker_takes_precomputed_features(clip_and_trackers):
    model, clip, eager, compiled = clip_and_trackers
    want, got = _run(eager, clip, 3)[-1], None
    compiled.reset()
    for t in range(3):
        images, pose = clip.frame(t)
        with torch.no_grad():
            features = model.encode(images[:, None])
        got = compiled.step(images, pose, features=features)
    for name in ("joints_headset", "proposal", "cholesky"):
        torch.testing.assert_close(getattr(got, name), getattr(want, name), atol=1e-5, rtol=0)
    assert not torch.equal(got.proposal, _run(eager, clip, 2)[-1].proposal), "frames must differ for this to test"


@pytest.mark.parametrize("mistake, message", [
    ("swapped", r"features must be model.encode\(images\[:, None\]\).*got shapes"),
    ("no frame axis", "got shapes"),
    ("one tensor", "got Tensor"),
    ("float64", "features must be torch.float32"),
])
def test_both_trackers_refuse_misshapen_features_before_the_graph(clip_and_trackers, mistake, message):
    model, clip, eager, compiled = clip_and_trackers
    images, pose = clip.frame(0)
    with torch.no_grad():
        feats, pos = model.encode(images[:, None])
    features = {"swapped": (pos, feats), "no frame axis": (feats[:, 0], pos), "one tensor": feats,
                "float64": (feats.double(), pos.double())}[mistake]
    for tracker in (eager, compiled):
        tracker.reset()
        with pytest.raises(ValueError, match=message):
            tracker.step(images, pose, features=features)
        assert tracker.frames_seen == 0


@pytest.mark.parametrize("mistake, message", [
    ("0-255", "look like 0-255 pixel values"),
    ("nan", "images contain non-finite values"),
    ("pose", "world_from_headset is not a rigid transform"),
    ("nan pose", "world_from_headset contains non-finite values"),
])
def test_compiled_tracker_raises_the_eager_errors_and_keeps_its_state(clip_and_trackers, mistake, message):
    model, clip, eager, compiled = clip_and_trackers
    images, pose = clip.frame(0)
    if mistake == "0-255":
        images = images * 255
    elif mistake == "nan":
        images = images.clone()
        images[0, 0, 0, 0, 0] = float("nan")
    elif mistake == "pose":
        pose = pose.clone()
        pose[0, 0, 0] = 2.0
    else:
        pose = pose.clone()
        pose[0, 1, 3] = float("nan")
    for tracker in (eager, compiled):
        tracker.reset()
        tracker.step(*clip.frame(0))
        with pytest.raises(ValueError, match=message):
            tracker.step(images, pose)
        assert tracker.frames_seen == 1, "a rejected frame must not enter the cache"
    with pytest.raises(ValueError, match="takes 2 views"):  # shapes are checked before the graph
        compiled.step(images[:, :1], clip.frame(0)[1])


def test_compiled_tracker_refuses_changed_weights(tiny_model_and_rig):
    model, rig = tiny_model_and_rig()
    h, w = model.cfg.image_size
    tracker = model.stream(rig, compile="eager")  # records the weights' versions when built
    with torch.no_grad():
        next(model.parameters()).add_(1.0)
    with pytest.raises(RuntimeError, match="weights changed"):
        tracker.step(*synthetic_clip(rig, 1, 1, h, w).frame(0))


def test_compiled_tracker_of_an_identity_model_asks_for_the_subject():
    from epfv2_zoo import create_model

    model = create_model("epfv2-tiny", query__identity_dim=3).eval()
    h, w = model.cfg.image_size
    tracker = model.stream(compile="eager")  # its warm-up step feeds a blank subject
    with pytest.raises(ValueError, match=r"identity metadata subject of shape \(1, 3\), got None"):
        tracker.step(*synthetic_clip(model.default_rig, 1, 1, h, w).frame(0))  # before the graph: no dynamo error


def test_a_baseline_tracker_refuses_features():
    from epfv2_zoo import create_model

    model = create_model("epfv1-small").eval()
    h, w = model.cfg.image_size
    images, pose = synthetic_clip(model.default_rig, 1, 1, h, w).frame(0)
    tracker = model.stream()
    with torch.no_grad():
        maps = model.encode_maps(images[:, None])  # what a user might have computed elsewhere
    with pytest.raises(ValueError, match="takes no features="):
        tracker.step(images, pose, features=(maps, maps))
    assert tracker.frames_seen == 0


def test_compile_refuses_the_lstm_baseline():
    from epfv2_zoo import create_model

    model = create_model("egobody3m-lstm-small").eval()
    with pytest.raises(ValueError, match="LSTM.*without compile=True"):
        model.stream(compile="eager")


@pytest.mark.large
def test_inductor_tracker_equals_eager(clip_and_trackers):
    model, clip, eager, _ = clip_and_trackers
    tracker = model.stream(clip.rig, compile=True)
    for g, e in zip(_run(tracker, clip), _run(eager, clip)):
        torch.testing.assert_close(g.joints_headset, e.joints_headset, atol=1e-5, rtol=0)
        torch.testing.assert_close(g.proposal, e.proposal, atol=1e-5, rtol=0)
        # Inductor's vectorised exp / softplus differ from ATen's by a few float32 ulps, which the Cholesky factor
        # (about 1 in size) carries into its 1e-5 digit.
        torch.testing.assert_close(g.cholesky, e.cholesky, atol=1e-4, rtol=0)
