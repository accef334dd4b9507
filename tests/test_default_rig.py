"""One equipped model from every entry point: ``create_model`` and ``load`` both give an ``EPFv2`` with its declared
``default_rig`` and provenance; ``stream()`` and ONNX export default to that rig, so an exported Double Sphere model
carries its own camera models."""

from __future__ import annotations

import pytest
import torch

from epfv2_zoo import create_model, list_models, load
from epfv2_zoo.export.check import check_export
from epfv2_zoo.export.onnx_export import export_onnx
from epfv2_zoo.models.registry import default_rig_name, get_config, preset_rig


@pytest.mark.parametrize("name", list_models())
def test_every_preset_declares_a_rig_that_fits_it(name):
    cfg = get_config(name)
    rig = preset_rig(cfg, default_rig_name(name))
    assert rig.num_views == cfg.num_views and rig.channels == cfg.backbone.in_chans
    assert {(c.height, c.width) for c in rig.cameras} == {tuple(cfg.image_size)}


def test_create_model_is_equipped_like_load():
    model = create_model("epfv2-tiny")
    assert model.default_rig.camera_names == ("cam0", "cam3")  # the preset's 2 views: the side cameras
    assert model.provenance.source == "create_model" and model.provenance.weights == "random init"
    four = create_model("epfv2-tiny", num_views=4, image_size=(32, 48))
    assert four.default_rig.num_views == 4 and four.default_rig.cameras[0].width == 48
    assert "num_views" in four.provenance.notes[0]
    assert create_model("epfv2-tiny", num_views=5).default_rig is None  # no camera set of the rig fits
    with pytest.raises(ValueError, match="has no default_rig"):
        create_model("epfv2-tiny", num_views=5).stream()
    loaded = load("epfv2-small-synth")
    assert loaded.default_rig.num_views == 4 and loaded.provenance.source == "bundled"
    h, w = loaded.cfg.image_size
    out = loaded.stream().step(torch.full((4, 1, h, w), 0.4), torch.eye(4))  # no rig argument needed
    assert out.joints_headset.shape == (1, 26, 3)


def test_a_rig_of_another_size_is_refused_by_the_tracker():
    model = create_model("epfv2-tiny")
    with pytest.raises(ValueError, match="differ from the model's input 80x64"):
        model.stream(model.default_rig.resized(96, 64))


def test_export_without_a_rig_carries_the_models_own_double_sphere_cameras(tmp_path):
    model = load("epfv2-small-synth")
    exported = export_onnx(model, tmp_path / "small.onnx", "stream")
    assert exported.view_models == ("double_sphere",) * 4 and exported.rig == model.default_rig
    report = check_export(model, exported, batch_size=1, frames=model.cfg.decoder.window + 2)
    assert report.passed, report.summary()
