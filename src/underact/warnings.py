"""Warning classes of underact; every warning we emit subclasses :class:`UnderactWarning`."""

from __future__ import annotations

__all__ = ["ModelWarning", "UnderactWarning"]


class UnderactWarning(UserWarning):
    """Root of every warning emitted by underact."""


class ModelWarning(UnderactWarning):
    """A hand model contains something the analysis does not use (e.g. a joint motor)."""
