"""Convex decomposition of non-convex meshes with CoACD, cached on disk by mesh hash.

MuJoCo collides a mesh geom by its convex hull, so a non-convex object (a mug, a bowl, a scanned
tool) must enter a scene as several convex pieces. :func:`convex_decomposition` runs CoACD
(Wei et al., SIGGRAPH 2022; ``coacd`` on PyPI, MIT) once per mesh and caches the pieces.

Cache
-----
* folder: the ``cache_dir`` argument, else ``$UNDERACT_CACHE_DIR/convex``, else
  ``$XDG_CACHE_HOME/underact/convex``, else ``~/.cache/underact/convex``;
* key: sha256 of the mesh's vertex and face bytes (:func:`~underact.model.objects.mesh_sha256`),
  the CoACD parameters and the coacd version; file ``<key>.npz``, written atomically (temporary
  file in the same folder, fsync, ``os.replace``), so concurrent workers never see half a file;
* a cache file that cannot be read or fails validation is recomputed and rewritten, with a
  :class:`CacheWarning`; an unwritable folder also warns, and the parts are still returned.

CoACD settings
--------------
CoACD runs with a fixed seed (deterministic output) and reduced search effort
(:data:`COACD_PARAMETERS`). Measured on 2 shared cores (CoACD 1.0.14, threshold 0.05), against
CoACD's defaults on the same meshes: glass 1.5 s vs 5.3 s (22 vs 17 pieces), mug 4.7 s vs
17.5 s (23 vs 24), banana 0.7 s vs 3.4 s (4 vs 4). ``bench/objects.py`` times the whole
built-in set cold and warm. Each piece is re-hulled with qhull so its faces are wound outwards.
An already convex mesh skips CoACD (and the cache) and is returned as its own hull.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import warnings
import zipfile
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import trimesh

from underact.atomic import discard_temporary, sibling_temp_file
from underact.exceptions import GeometryError, InputError, MissingDependency
from underact.model.collision import CollisionPart, mesh_sha256
from underact.warnings import CacheWarning

__all__ = ["CACHE_FORMAT", "COACD_PARAMETERS", "DEFAULT_THRESHOLD", "CacheWarning",
           "cache_path", "convex_decomposition", "default_cache_dir"]

CACHE_FORMAT = "underact.convex.v1"
DEFAULT_THRESHOLD = 0.05
"""CoACD concavity threshold (fraction of the mesh's bounding-box diagonal); lower = more parts."""

COACD_PARAMETERS: MappingProxyType[str, Any] = MappingProxyType({
    "preprocess_mode": "auto",  # remesh only non-manifold input
    "preprocess_resolution": 50,
    "resolution": 500,  # CoACD default 2000
    "mcts_nodes": 10,  # default 20
    "mcts_iterations": 30,  # default 150
    "mcts_max_depth": 2,  # default 3
    "max_convex_hull": -1,
    "merge": True,
    "max_ch_vertex": 64,  # default 256; MuJoCo hulls stay small
    "seed": 0,
})
"""CoACD keyword arguments besides ``threshold`` (all part of the cache key)."""


def default_cache_dir() -> Path:
    """Folder of the convex-decomposition cache (see the module docstring)."""
    root = os.environ.get("UNDERACT_CACHE_DIR")
    if root:
        return Path(root).expanduser() / "convex"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "underact" / "convex"


def _coacd_version() -> str:
    try:
        return importlib.metadata.version("coacd")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def cache_path(mesh: trimesh.Trimesh, *, cache_dir: Path | None = None,
               threshold: float = DEFAULT_THRESHOLD) -> Path:
    """Cache file that holds (or will hold) the decomposition of ``mesh``."""
    settings = {"threshold": float(threshold), **COACD_PARAMETERS, "coacd": _coacd_version(),
                "format": CACHE_FORMAT}
    digest = hashlib.sha256(json.dumps(settings, sort_keys=True).encode())
    digest.update(mesh_sha256(mesh.vertices, mesh.faces).encode())
    return (cache_dir if cache_dir is not None else default_cache_dir()) / \
        f"{digest.hexdigest()}.npz"


def convex_decomposition(mesh: trimesh.Trimesh, *, cache_dir: Path | None = None,
                         threshold: float = DEFAULT_THRESHOLD) -> tuple[CollisionPart, ...]:
    """Convex pieces whose union approximates ``mesh``, computed once and cached.

    Parameters
    ----------
    mesh
        Surface, [m], object frame.
    cache_dir
        Cache folder; None: :func:`default_cache_dir`.
    threshold
        CoACD concavity threshold in (0, 1].

    Returns
    -------
    tuple[CollisionPart, ...]
        ``mesh`` parts, vertices in the object frame [m], faces wound outwards; one part (the
        hull) when ``mesh`` is already convex.

    Raises
    ------
    InputError
        ``threshold`` outside (0, 1].
    GeometryError
        CoACD failed or returned no piece.
    MissingDependency
        coacd is not installed.
    """
    if not 0.0 < threshold <= 1.0:
        raise InputError(f"convex decomposition threshold must be in (0, 1], got {threshold}")
    vertices = np.asarray(mesh.vertices, dtype=float)
    if mesh.is_volume and mesh.is_convex:
        return (_hull_part(vertices),)
    path = cache_path(mesh, cache_dir=cache_dir, threshold=threshold)
    cached = _read_cache(path)
    if cached is not None:
        return cached
    parts = tuple(_hull_part(piece) for piece in _run_coacd(mesh, threshold))
    _write_cache(path, parts)
    return parts


def _hull_part(points: np.ndarray[Any, Any]) -> CollisionPart:
    hull = trimesh.convex.convex_hull(np.asarray(points, dtype=float))
    return CollisionPart(kind="mesh", vertices=np.array(hull.vertices, dtype=float),
                         faces=np.array(hull.faces, dtype=np.intp))


def _run_coacd(mesh: trimesh.Trimesh, threshold: float) -> list[np.ndarray[Any, Any]]:
    """Vertex arrays of CoACD's pieces (log silenced, fixed seed)."""
    try:
        import coacd
    except ImportError as err:
        raise MissingDependency("convex decomposition needs coacd: pip install coacd") from err
    coacd.set_log_level("error")
    try:
        pieces = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices, dtype=float),
                                            np.asarray(mesh.faces, dtype=np.int32)),
                                 threshold=float(threshold), **COACD_PARAMETERS)
    except Exception as err:  # a C++ failure surfaces as anything
        raise GeometryError(f"CoACD convex decomposition failed: {type(err).__name__}: "
                            f"{err}") from err
    result = [np.asarray(v, dtype=float) for v, _ in pieces if len(v) >= 4]
    if not result:
        raise GeometryError("CoACD convex decomposition returned no convex piece")
    return result


def _read_cache(path: Path) -> tuple[CollisionPart, ...] | None:
    """Parts from a cache file; None when absent; warns and returns None when corrupt."""
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["format"]) != CACHE_FORMAT:
                raise ValueError(f"format {str(data['format'])!r}")
            count = int(data["count"])
            return tuple(CollisionPart(kind="mesh", vertices=data[f"vertices_{i}"],
                                       faces=data[f"faces_{i}"]) for i in range(count))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, GeometryError) as err:
        warnings.warn(f"{path}: unreadable convex-decomposition cache file, recomputing "
                      f"({type(err).__name__}: {err})", CacheWarning, stacklevel=3)
        return None


def _write_cache(path: Path, parts: tuple[CollisionPart, ...]) -> None:
    """Write the parts atomically; warn (do not fail) when the folder is not writable."""
    arrays: dict[str, Any] = {"format": np.array(CACHE_FORMAT), "count": np.array(len(parts))}
    for i, part in enumerate(parts):
        arrays[f"vertices_{i}"] = part.vertices
        arrays[f"faces_{i}"] = np.asarray(part.faces, dtype=np.int64)
    tmp: Path | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = sibling_temp_file(path, ".tmp")
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **arrays)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
        tmp = None
    except OSError as err:
        warnings.warn(f"{path}: cannot write the convex-decomposition cache: "
                      f"{err.strerror or err}", CacheWarning, stacklevel=3)
    finally:
        if tmp is not None:
            discard_temporary(tmp)
