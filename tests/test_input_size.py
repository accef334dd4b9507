"""One input size: ``EPFv2Config.image_size``, which every backbone (ViTs included) is built for; the older duplicate
``backbone.image_size`` of published files and the ``backbone__image_size`` override still work, and disagree loudly.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest
import torch

from epfv2_zoo.models.config import EPFv2Config
from epfv2_zoo.models.registry import create_model, get_config

def _vit_grid(model) -> tuple[int, int]:
    return tuple(model.backbone.model.patch_embed.grid_size)


def test_create_model_sizes_a_dinov3_patch_grid_from_image_size():
    model = create_model("epfv2-dinov3-s", image_size=(64, 96)).eval()
    assert _vit_grid(model) == (64 // 16, 96 // 16)
    assert tuple(model.backbone.model.patch_embed.img_size) == (64, 96)
    assert model.backbone.reduction == 16
    with torch.no_grad():
        feats = model.backbone(torch.rand(1, 1, 64, 96))
    assert feats.shape[-2:] == (4, 6)  # the token grid of one view, (H / 16, W / 16)
    assert _vit_grid(create_model("epfv2-dinov3-s")) == (256 // 16, 320 // 16)  # the preset's own size


def test_the_backbone_config_has_no_size_of_its_own():
    cfg = get_config("epfv2-dinov3-s", image_size=(64, 96))
    assert "image_size" not in cfg.to_dict()["backbone"] and cfg.to_dict()["image_size"] == [64, 96]


def test_the_deprecated_override_sets_the_one_size():
    with pytest.warns(FutureWarning, match="backbone__image_size is deprecated"):
        model = create_model("epfv2-dinov3-s", backbone__image_size=(32, 48))
    assert tuple(model.cfg.image_size) == (32, 48) and _vit_grid(model) == (2, 3)
    with pytest.warns(FutureWarning):
        assert get_config("epfv2-tiny", image_size=[32, 48], backbone__image_size=[32, 48]).image_size == (32, 48)
    with pytest.warns(FutureWarning), pytest.raises(ValueError, match="disagree"):
        get_config("epfv2-tiny", image_size=(32, 48), backbone__image_size=(64, 80))


#: config.json files of bundled folders as an earlier version wrote them, before the size was stated once (their
#: backbone section repeats it); the folders have since been republished in the current form.
OLDER_DIR = Path(__file__).parent / "fixtures" / "older_config_json"
OLDER = sorted(p.name for p in OLDER_DIR.glob("*.json"))


def _model_json(name: str) -> dict:
    return json.loads((OLDER_DIR / name).read_text())["model"]


def test_the_older_files_are_in_the_older_form():
    assert OLDER == ["egobody3m-lstm-small.synth.json", "epfv1-small.synth.json", "epfv2-small.synth.json"]
    assert all("image_size" in _model_json(name)["backbone"] for name in OLDER)


@pytest.mark.parametrize("name", OLDER)
def test_published_config_json_with_the_older_key_loads(name):
    data = _model_json(name)
    assert data["backbone"]["image_size"] == data["image_size"]  # written before the size was stated once
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a published file loads quietly
        cfg = EPFv2Config.from_dict(data)
    assert list(cfg.image_size) == data["image_size"]
    assert EPFv2Config.from_dict(cfg.to_dict()) == cfg


def test_an_older_key_that_disagrees_is_an_error():
    data = get_config("epfv2-tiny").to_dict()
    data["backbone"]["image_size"] = [32, 48]
    with pytest.raises(ValueError, match=r"backbone.image_size \[32, 48\] disagrees with image_size \[64, 80\]"):
        EPFv2Config.from_dict(data)
    data["backbone"]["image_size"] = None  # the older field's default: the model's size
    assert EPFv2Config.from_dict(data) == get_config("epfv2-tiny")
