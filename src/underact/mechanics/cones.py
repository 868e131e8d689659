r"""Linearised friction cones as wrench generators (paper eq 1–2, with D_i explicit).

A contact wrench is a nonnegative combination of generators, ``c_i = Σ_k β_ik g_ik``, β ≥ 0.
Each generator is a 6-vector in the world frame: the force the hand applies to the object (3)
and the moment about the contact point (3).

* point contact, μ > 0: m edges ``n + μ (cos φ_k t1 + sin φ_k t2)``, ``φ_k = 2πk/m``
  (the inscribed polygon: contains every force whose tangential part is ≤ μ cos(π/m) f_n);
* point contact, μ = 0: one generator, n;
* soft finger adds two torsion generators ``(n, ±γ n)`` with γ = torsional_mu [m]: a linear,
  conservative (inscribed) model of the limit surface ``|f_t|/μ + |m_n|/γ ≤ f_n``.
"""

from __future__ import annotations

import numpy as np

from underact.exceptions import ProblemDefinitionError
from underact.typed import BoolArray, FloatArray, IntArray

__all__ = ["build_contact_generators", "build_generator_candidates"]


def build_contact_generators(
    frames: FloatArray,
    mu: FloatArray,
    torsional_mu: FloatArray,
    *,
    num_edges: int,
) -> tuple[FloatArray, IntArray]:
    """Wrench generators of all contacts, stacked.

    Parameters
    ----------
    frames
        (k, 3, 3) float, world: contact frames from :func:`compute_contact_frames`.
    mu
        (k,) float, ≥ 0: Coulomb coefficients.
    torsional_mu
        (k,) float, [m], ≥ 0: soft-finger torsion coefficients (0 for point contacts).
    num_edges
        m ≥ 3, edges of each friction polygon.

    Returns
    -------
    generators
        (g, 6) float, world: [force (N per unit β); moment about the contact point (N·m)].
    contact_index
        (g,) int: which contact each generator belongs to (generators are grouped by contact,
        in contact order).
    """
    candidates, keep = build_generator_candidates(frames, mu, torsional_mu,
                                                  num_edges=num_edges)
    k, width, _ = candidates.shape
    if keep is None:
        return (candidates.reshape(k * width, 6),
                np.repeat(np.arange(k, dtype=np.intp), width))
    contact_index = np.repeat(np.arange(k, dtype=np.intp), width).reshape(keep.shape)
    return candidates[keep], contact_index[keep]


def build_generator_candidates(
    frames: FloatArray,
    mu: FloatArray,
    torsional_mu: FloatArray,
    *,
    num_edges: int,
) -> tuple[FloatArray, BoolArray | None]:
    """The generators of :func:`build_contact_generators`, grouped per contact.

    Parameters are those of :func:`build_contact_generators`.

    Returns
    -------
    candidates
        (k, c, 6) float, world: c = m when every contact is a point contact with μ > 0 (the
        common case), else m + 2 candidates per contact (m edges, then the two torsion
        generators).
    keep
        None when every candidate is a generator, else (k, c) bool: which candidates are (in
        that order they are the rows of :func:`build_contact_generators`).
    """
    if isinstance(num_edges, bool) or not isinstance(num_edges, int | np.integer) or num_edges < 3:
        raise ProblemDefinitionError(
            f"friction cones need an integer ≥ 3 of edges (friction_edges), got {num_edges!r}")
    mu = np.asarray(mu, dtype=float)
    torsional = np.asarray(torsional_mu, dtype=float)
    k = frames.shape[0]
    if mu.shape != (k,) or torsional.shape != (k,):
        raise ProblemDefinitionError("mu and torsional_mu need one value per contact")
    n, t1, t2 = frames[:, None, :, 0], frames[:, None, :, 1], frames[:, None, :, 2]
    phi = 2.0 * np.pi * np.arange(num_edges) / num_edges
    tangent = np.cos(phi)[None, :, None] * t1 + np.sin(phi)[None, :, None] * t2  # (k, m, 3)
    plain = bool(np.all(mu > 0.0)) and not np.any(torsional)  # the common case: no masking
    generators = np.zeros((k, num_edges if plain else num_edges + 2, 6))
    generators[:, :num_edges, :3] = n + mu[:, None, None] * tangent
    if plain:
        return generators, None
    generators[:, num_edges:, :3] = n
    generators[:, num_edges:, 3:] = (np.stack((torsional, -torsional), axis=1)[:, :, None]
                                     * n)
    return generators, _generator_mask(mu, torsional, num_edges)


def _generator_mask(mu: FloatArray, torsional: FloatArray, num_edges: int) -> BoolArray:
    """Which of the (k, m + 2) candidate generators exist."""
    keep = np.zeros((mu.shape[0], num_edges + 2), dtype=bool)
    keep[:, 0] = True
    keep[:, 1:num_edges] = (mu > 0.0)[:, None]
    keep[:, num_edges:] = (torsional > 0.0)[:, None]
    return keep
