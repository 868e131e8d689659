"""CoACD convex decomposition and its on-disk cache (underact.model.decompose)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

import underact.model.decompose as decompose
from underact.exceptions import InputError
from underact.model.decompose import (
    CacheWarning,
    cache_path,
    convex_decomposition,
    default_cache_dir,
)
from underact.model.household import builtin_object
from underact.model.objects import CollisionPart, load_object


def _l_shape() -> trimesh.Trimesh:
    """Two 20 mm bars meeting at a right angle: the notch at (+x, +y) is outside."""
    a = trimesh.creation.box(extents=[0.06, 0.02, 0.02]).apply_translation([0.02, 0.0, 0.0])
    b = trimesh.creation.box(extents=[0.02, 0.06, 0.02]).apply_translation([0.0, 0.02, 0.0])
    union: trimesh.Trimesh = trimesh.boolean.union([a, b], engine="manifold")
    return union


@pytest.fixture
def coacd_calls(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Counts CoACD runs (the real CoACD still runs)."""
    calls: list[int] = []
    real = decompose._run_coacd

    def counting(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(decompose, "_run_coacd", counting)
    return calls


def _inside_any(parts: tuple[CollisionPart, ...], points: np.ndarray) -> np.ndarray:
    inside: np.ndarray = np.any([part.contains(points) for part in parts], axis=0)
    return inside


def test_l_shape_is_split_into_convex_parts(tmp_path: Path) -> None:
    parts = convex_decomposition(_l_shape(), cache_dir=tmp_path)
    assert len(parts) >= 2
    for part in parts:
        assert part.kind == "mesh" and part.to_trimesh().is_convex
    arm_points = np.array([[0.045, 0.0, 0.0], [0.0, 0.045, 0.0], [0.0, 0.0, 0.0]])
    assert _inside_any(parts, arm_points).all()
    notch = np.array([[0.03, 0.03, 0.0], [0.025, 0.025, 0.005]])
    assert not _inside_any(parts, notch).any()


def test_second_call_reads_the_cache(tmp_path: Path, coacd_calls: list[int]) -> None:
    mesh = _l_shape()
    start = time.perf_counter()
    first = convex_decomposition(mesh, cache_dir=tmp_path)
    cold = time.perf_counter() - start
    assert [p.name for p in tmp_path.iterdir()] == [cache_path(mesh, cache_dir=tmp_path).name]
    start = time.perf_counter()
    second = convex_decomposition(mesh, cache_dir=tmp_path)
    warm = time.perf_counter() - start
    assert second == first
    assert len(coacd_calls) == 1
    assert warm < cold


def test_decomposition_is_deterministic(tmp_path: Path) -> None:
    mesh = _l_shape()
    assert convex_decomposition(mesh, cache_dir=tmp_path / "a") == \
        convex_decomposition(mesh, cache_dir=tmp_path / "b")


@pytest.mark.parametrize("damage", ["garbage", "truncate", "wrong_format"])
def test_corrupt_cache_is_recomputed(tmp_path: Path, coacd_calls: list[int],
                                     damage: str) -> None:
    mesh = _l_shape()
    first = convex_decomposition(mesh, cache_dir=tmp_path)
    path = cache_path(mesh, cache_dir=tmp_path)
    if damage == "garbage":
        path.write_bytes(b"not an npz file")
    elif damage == "truncate":
        path.write_bytes(path.read_bytes()[:200])
    else:
        np.savez(path, format=np.array("something.else"), count=np.array(0))
    with pytest.warns(CacheWarning, match="unreadable convex-decomposition cache"):
        again = convex_decomposition(mesh, cache_dir=tmp_path)
    assert again == first and len(coacd_calls) == 2
    assert convex_decomposition(mesh, cache_dir=tmp_path) == first  # rewritten: no warning
    assert len(coacd_calls) == 2


def test_cache_key_depends_on_mesh_and_threshold(tmp_path: Path) -> None:
    mesh = _l_shape()
    moved = mesh.copy().apply_translation([0.001, 0.0, 0.0])
    keys = {cache_path(mesh, cache_dir=tmp_path), cache_path(moved, cache_dir=tmp_path),
            cache_path(mesh, cache_dir=tmp_path, threshold=0.1)}
    assert len(keys) == 3
    assert cache_path(mesh.copy(), cache_dir=tmp_path) == cache_path(mesh, cache_dir=tmp_path)


def test_convex_mesh_skips_coacd(tmp_path: Path, coacd_calls: list[int]) -> None:
    box = trimesh.creation.box(extents=[0.01, 0.02, 0.03])
    (part,) = convex_decomposition(box, cache_dir=tmp_path)
    assert part.to_trimesh().volume == pytest.approx(6e-6)
    assert coacd_calls == [] and list(tmp_path.iterdir()) == []


def test_default_cache_dir_follows_the_environment(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("UNDERACT_CACHE_DIR", str(tmp_path / "root"))
    assert default_cache_dir() == tmp_path / "root" / "convex"
    convex_decomposition(_l_shape())
    assert len(list((tmp_path / "root" / "convex").glob("*.npz"))) == 1
    monkeypatch.delenv("UNDERACT_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "underact" / "convex"


def test_unwritable_cache_warns_and_still_returns_parts(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should be")
    with pytest.warns(CacheWarning, match="cannot write"):
        parts = convex_decomposition(_l_shape(), cache_dir=blocker / "cache")
    assert len(parts) >= 2


@pytest.mark.parametrize("threshold", [0.0, -0.1, 1.5])
def test_bad_threshold(tmp_path: Path, threshold: float) -> None:
    with pytest.raises(InputError, match="threshold"):
        convex_decomposition(_l_shape(), cache_dir=tmp_path, threshold=threshold)


def test_loaded_non_convex_object_goes_through_the_cache(tmp_path: Path) -> None:
    path = tmp_path / "l.obj"
    _l_shape().export(path)
    obj = load_object(path)
    parts = obj.collision_parts(cache_dir=tmp_path / "cache")
    assert len(parts) >= 2 and len(list((tmp_path / "cache").iterdir())) == 1
    assert obj.collision_parts(cache_dir=tmp_path / "cache") == parts


@pytest.mark.slow
def test_coacd_on_the_mug_mesh(tmp_path: Path) -> None:
    mug = builtin_object("mug")
    parts = convex_decomposition(mug.mesh, cache_dir=tmp_path)
    assert len(parts) >= 5
    points = np.random.default_rng(3).uniform(mug.bounds[0], mug.bounds[1], (800, 3))
    in_mesh = mug.contains(points)
    assert _inside_any(parts, points)[in_mesh].mean() > 0.95  # CoACD covers the solid
