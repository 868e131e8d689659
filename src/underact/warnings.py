"""Warning classes of underact; every warning we emit subclasses :class:`UnderactWarning`."""

from __future__ import annotations

__all__ = ["CacheWarning", "GraspFitWarning", "MeshWarning", "ModelWarning", "UnderactWarning"]


class UnderactWarning(UserWarning):
    """Root of every warning emitted by underact."""


class ModelWarning(UnderactWarning):
    """A hand model contains something the analysis does not use (e.g. a joint motor)."""


class MeshWarning(UnderactWarning):
    """An object mesh is usable but suspicious: an open surface, or an implausible size."""


class CacheWarning(UnderactWarning):
    """A cache file was unreadable (recomputed) or could not be written."""


class GraspFitWarning(UnderactWarning):
    """A grasp the hand cannot take as given (:mod:`underact.model.fit`).

    A joint outside its range, or a contact point off its link at the grasp's posture: often
    degrees for radians, or millimetres for metres.
    """
