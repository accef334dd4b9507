"""timm's naming: architectures (``epfv2-small``) and weights ``arch.tag`` (``epfv2-small.synth``) in one namespace.

Every weight ``list_models(pretrained=True)`` lists goes through ``create_model(name, pretrained=True)``, ``load`` and
``torch.hub.load(clone, name, source="local")``; a bare architecture means its default tag; the names of the first
release still load, with one warning line; ``list_models`` takes a wildcard.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import torch
from huggingface_hub import constants

import epfv2_zoo
from epfv2_zoo.hub.errors import NotYetTrainedError, UnknownModelError
from epfv2_zoo.hub.records import DEPRECATED_NAMES, get_record, list_planned
from epfv2_zoo.models.registry import default_weights

REPO = Path(__file__).resolve().parents[1]
WEIGHTS = epfv2_zoo.list_models(pretrained=True)


@pytest.fixture(autouse=True)
def _offline_empty_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hf-cache"))
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)


def test_weights_are_named_arch_dot_tag():
    assert WEIGHTS == ["egobody3m-lstm-small.synth", "epfv1-small.synth", "epfv2-mnv4s.synth", "epfv2-r18.synth",
                       "epfv2-small.synth"]
    for name in WEIGHTS + list_planned():
        arch, _, tag = name.rpartition(".")
        assert arch in epfv2_zoo.list_models() and tag and get_record(name).architecture == arch


def test_list_models_takes_a_wildcard_as_timm_does():
    assert epfv2_zoo.list_models("*r18*") == ["egobody3m-lstm-r18", "epfv1-r18", "epfv2-r18", "epfv2-r18-sf"]
    assert epfv2_zoo.list_models("epfv2-small*", pretrained=True) == ["epfv2-small.synth"]
    # planned weights (epfv2-r18.als, epfv1-r18.synth, ...) are not listed as loadable
    assert epfv2_zoo.list_models("*r18*", pretrained=True) == ["epfv2-r18.synth"]
    assert epfv2_zoo.list_models(filter="") == epfv2_zoo.list_models()
    with pytest.raises(TypeError, match="pretrained=True"):
        epfv2_zoo.list_models(True)


@pytest.mark.parametrize("name", WEIGHTS)
def test_every_weight_goes_through_create_model_and_load(name):
    model = epfv2_zoo.create_model(name, pretrained=True)
    assert model.hub_info.name == name and model.hub_info.verified and not model.training
    loaded = epfv2_zoo.load(name)
    for key, value in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key
    # the bare architecture means the same weights
    arch = name.rpartition(".")[0]
    assert default_weights(arch) == name and epfv2_zoo.load(arch).hub_info.name == name


def test_create_model_without_pretrained_builds_the_architecture_of_a_weight_name():
    model = epfv2_zoo.create_model("epfv2-small.synth")
    assert model.cfg.name == "epfv2-small" and model.provenance.weights == "random init"
    assert epfv2_zoo.create_model("epfv2-tiny", decoder__window=2).cfg.decoder.window == 2
    with pytest.raises(ValueError, match="no overrides"):
        epfv2_zoo.create_model("epfv2-small.synth", pretrained=True, decoder__window=2)
    with pytest.raises(UnknownModelError, match="Did you mean 'epfv2-small.synth'"):
        epfv2_zoo.create_model("epfv2-small.synht")


def test_a_bare_architecture_without_weights_says_not_yet_trained():
    with pytest.raises(NotYetTrainedError, match="'epfv2-r50.synth' is not yet trained"):
        epfv2_zoo.create_model("epfv2-r50", pretrained=True)
    with pytest.raises(NotYetTrainedError, match="'epfv2-tiny' has no weights"):
        epfv2_zoo.load("epfv2-tiny")


def test_old_names_load_with_one_warning_line():
    with pytest.warns(FutureWarning) as caught:
        model = epfv2_zoo.load("epfv2-small-synth")
    messages = [str(w.message) for w in caught if issubclass(w.category, FutureWarning)]
    assert messages == ["the weight name 'epfv2-small-synth' is deprecated, use 'epfv2-small.synth' (removed in 0.2)"]
    assert model.hub_info.name == "epfv2-small.synth"
    with pytest.warns(FutureWarning, match="'epfv2-r18.als'"):
        assert get_record("epfv2-r18-als").name == "epfv2-r18.als"
    assert set(DEPRECATED_NAMES.values()) <= set(WEIGHTS + list_planned())


def test_new_names_warn_nothing():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        epfv2_zoo.load("epfv2-small.synth")
        epfv2_zoo.load("epfv1-small")


@pytest.mark.parametrize("name, kwargs", [("epfv2-small.synth", {}), ("epfv1-small", {"pretrained": True})])
def test_torch_hub_loads_from_a_clone_offline(name, kwargs):
    model = torch.hub.load(str(REPO), name, source="local", **kwargs)
    assert model.hub_info.source == "bundled" and model.hub_info.verified


def test_hubconf_has_an_entry_per_architecture_and_weight():
    import importlib.util

    spec = importlib.util.spec_from_file_location("hubconf_under_test", REPO / "hubconf.py")
    hubconf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hubconf)
    entries = {n for n in dir(hubconf) if callable(getattr(hubconf, n)) and not n.startswith("_")}
    assert entries == set(WEIGHTS) | set(epfv2_zoo.list_models())
    model = torch.hub.load(str(REPO), "epfv2-tiny", source="local")  # an architecture: random weights
    assert model.provenance.weights == "random init"
