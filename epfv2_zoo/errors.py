"""Errors shared across layers that a user can act on (the ``epfv2`` CLI reports them as one line)."""

from __future__ import annotations


class MissingExtraError(ImportError):
    """An optional dependency a feature needs is not installed; the message says how to install it."""
