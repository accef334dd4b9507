"""The top level, as timm's: ``list_models(filter, pretrained)`` and ``create_model(name, pretrained)`` over one
namespace of architectures (``epfv2-r18``) and their weights (``epfv2-r18.synth``).

It sits above the registry (:mod:`epfv2_zoo.models.registry`, architectures only) and the hub (weights), so neither
imports the other.
"""

from __future__ import annotations

from fnmatch import fnmatchcase
from typing import Any


def list_models(filter: str = "", pretrained: bool = False) -> list[str]:  # noqa: A002 (timm's argument name)
    """Registered architectures (``create_model`` names), or with ``pretrained=True`` the weight names ``arch.tag``
    that load without training (bundled inside the package or published on the Hub at a pinned revision);
    ``filter`` keeps the names matching a shell-style wildcard (``"*r18*"``), as in timm."""
    if not isinstance(filter, str):
        raise TypeError(f"filter is a wildcard string such as '*r18*', got {filter!r} (for weights pass "
                        "pretrained=True)")
    if pretrained:
        from epfv2_zoo.hub.records import list_weights

        names = list_weights(loadable=True)
    else:
        from epfv2_zoo.models.registry import list_models as architectures

        names = architectures()
    return [n for n in names if not filter or fnmatchcase(n, filter)]


def create_model(name: str, pretrained: bool = False, **overrides: Any):
    """The model ``name`` names: with ``pretrained=True`` its trained weights (:func:`epfv2_zoo.load`: ``arch.tag``,
    or a bare architecture for its default tag); otherwise its architecture with random weights (a tag is then
    ignored, as in timm), ``overrides`` and ``pretrained_backbone`` as in
    :func:`epfv2_zoo.models.registry.create_model`.

    Returns:
        An ``EPFv2`` with ``default_rig`` and ``provenance`` (eval mode when pretrained, train mode otherwise).
    """
    if pretrained:
        if overrides:
            raise ValueError(f"pretrained weights fix their config: no overrides ({sorted(overrides)}); build "
                             f"create_model({name!r}, **overrides) and load the weights into it yourself")
        from epfv2_zoo.hub.load import load

        return load(name)
    from epfv2_zoo.hub.records import architecture_of_name
    from epfv2_zoo.models.registry import create_model as build

    return build(architecture_of_name(name), **overrides)
