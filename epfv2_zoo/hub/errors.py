"""Exceptions of the weight hub, each with a message that says what to do next.

All derive from :class:`HubError`; those about bad user input also derive from ``ValueError`` so callers that
catch ``ValueError`` (the registry's convention for unknown names) keep working.
"""

from __future__ import annotations

#: The ways to get weights on a machine without Hub access, appended to "not reachable" messages.
OFFLINE_HELP = (
    "Ways forward: set HF_ENDPOINT to a reachable mirror of the Hub (e.g. a self-hosted one); or pre-populate the "
    "cache on a connected machine with `hf download <repo_id> --revision <rev>` and copy the cache "
    "(HF_HUB_CACHE) here; or pass a local folder in the repo layout (config.json, model.safetensors, rig.json) to "
    "`epfv2_zoo.load`; or train one (`epfv2 fit`) and publish it into a folder (`epfv2 publish`). The bundled weights "
    "(`epfv2_zoo.list_models(pretrained=True)`) need none of this."
)


class HubError(Exception):
    """Base class of every weight-hub error."""


class UnknownModelError(HubError, ValueError):
    """A name that is neither a published weight record, an ``hf-hub:`` id nor an existing folder."""


class NotYetTrainedError(HubError):
    """The record exists but no weights for it exist anywhere (not on the Hub, not in the local cache)."""


class HubUnreachableError(HubError):
    """The Hub (or ``HF_ENDPOINT``) could not be reached and the files are not in the local cache."""


class RevisionNotFoundError(HubError, ValueError):
    """The requested revision (branch, tag or commit) does not exist for the repo."""


class HashMismatchError(HubError):
    """A downloaded file's sha256 differs from the one pinned in the weight record."""


class WeightsMismatchError(HubError, ValueError):
    """The weights do not fit the architecture in ``config.json`` (missing / unexpected keys, shapes)."""


class RepoFormatError(HubError, ValueError):
    """A repo folder, ``config.json``, checkpoint or records file that does not follow the documented format."""
