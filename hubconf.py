"""``torch.hub`` entry points: ``torch.hub.load("path/to/clone", "epfv2-small.synth", source="local")``.

Every registered architecture (``epfv2-r18``: random weights unless ``pretrained=True``) and every weight that
loads (``arch.tag``: its trained weights) is an entry, as ``epfv2_zoo.create_model`` takes them; keyword arguments
go to it. Bundled weights need no network. The names hold dots and hyphens, so they are set as module attributes,
which is what ``torch.hub.load`` looks up.
"""

from __future__ import annotations

import epfv2_zoo

dependencies = ["torch", "timm", "huggingface_hub", "safetensors", "yaml", "jinja2"]


def _entry(name: str, pretrained: bool):
    def entry(pretrained: bool = pretrained, **kwargs):
        return epfv2_zoo.create_model(name, pretrained=pretrained, **kwargs)

    entry.__doc__ = f"epfv2_zoo.create_model({name!r}, pretrained=...) (default pretrained={pretrained})."
    return entry


for _name in epfv2_zoo.list_models():
    globals()[_name] = _entry(_name, pretrained=False)
for _name in epfv2_zoo.list_models(pretrained=True):
    globals()[_name] = _entry(_name, pretrained=True)
