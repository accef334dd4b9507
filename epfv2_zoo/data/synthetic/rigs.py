"""How the synthetic headsets are worn, and the synthetic rigs (re-exported from :mod:`epfv2_zoo.geometry.named_rigs`).

``headset_b_rig`` is also worn differently from the default headset (:data:`HEADSET_B_MOUNT`: glasses-like, lower,
further forward and tilted down), so the body seen from its headset frame differs from the default headset's, as it
does between real devices. :func:`get_mount` gives a rig's mount by name.
"""

from __future__ import annotations

from epfv2_zoo.data.synthetic.headset import EGOBODY3M_MOUNT, HeadsetMount
from epfv2_zoo.geometry.named_rigs import (  # noqa: F401  (re-exported: the synthetic data's rigs)
    EGOBODY3M_LIKE_RIG,
    HEADSET_B_RIG,
    PAPER_IMAGE_SIZE,
    default_rig,
    get_rig,
    headset_b_rig,
    rig_name,
)

#: How headset B sits on the head: its origin 2 cm lower and 2.5 cm further forward than the default headset's
#: (at the eyes, like glasses) and tilted 8 degrees down. Not observable from the headset pose alone: a model trained
#: on the default headset sees a constant shift and tilt of the body in the headset frame until it is fine-tuned.
HEADSET_B_MOUNT = HeadsetMount(offset_in_head=(0.0, 0.06, 0.09), pitch_deg=8.0)

_MOUNTS = {EGOBODY3M_LIKE_RIG: EGOBODY3M_MOUNT, HEADSET_B_RIG: HEADSET_B_MOUNT}


def get_mount(name: str) -> HeadsetMount:
    """How the synthetic rig ``name`` (its ``Rig.name`` or an alias, :func:`rig_name`) sits on the head."""
    return _MOUNTS[rig_name(name)]


