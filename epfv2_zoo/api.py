"""The top-level listing: architectures and loadable weights under one name, as timm's ``list_models(pretrained=)``."""

from __future__ import annotations


def list_models(pretrained: bool = False) -> list[str]:
    """Registered architectures (``create_model`` names: random or backbone-pretrained weights); with
    ``pretrained=True`` the weight names :func:`epfv2_zoo.load` resolves without training (bundled inside the package
    or published on the Hub at a pinned revision)."""
    if pretrained:
        from epfv2_zoo.hub.records import list_weights

        return list_weights(loadable=True)
    from epfv2_zoo.models.registry import list_models as architectures

    return architectures()
