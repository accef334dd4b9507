"""The training loaders' ``litdata.StreamingDataLoader``, with the epoch after a mid-epoch resume counted once.

litdata's loader replays a checkpoint's state while its ``restore`` flag is set (``load_state_dict`` sets it) and
clears the flag only when an iteration runs to its end. Lightning stops an epoch by the loader's length and never
pulls past the last batch, so after a resumed epoch the flag is still set: the next epoch's ``iter()`` replays the
spent state, yields nothing, and Lightning counts that empty epoch (``current_epoch`` one ahead from then on; litdata's
own epoch, which seeds the shuffle, advances only on the epoch after it). :class:`ResumableStreamingDataLoader` clears
the flag when a new iteration starts after the resumed one has yielded batches; an iteration dropped before its first
batch still leaves the flag to the next one, as litdata intends (with workers, it routes the replayed indices).
"""

from __future__ import annotations

from typing import Any

from litdata import StreamingDataLoader


class ResumableStreamingDataLoader(StreamingDataLoader):
    """``StreamingDataLoader`` whose ``iter()`` after a resumed epoch starts the next epoch (module docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._replayed = False  # a batch of the restored state was yielded

    def load_state_dict(self, obj: dict[str, Any]) -> None:
        super().load_state_dict(obj)
        self._replayed = False

    def __iter__(self) -> Any:
        if self.restore and self._replayed:  # the resumed epoch ran, unexhausted: this is the next one
            self.restore = False
        replaying = self.restore
        for batch in super().__iter__():
            self._replayed = self._replayed or replaying
            yield batch
