"""The pool file (format underact.grasps version 2): round trip and validation."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from underact.exceptions import GraspFileError
from underact.model.demo import demo_grasps
from underact.model.grasp_file import load_grasps, save_grasp_set, save_grasps
from underact.model.pool import GraspRecord, ObjectRef, QualityRecord
from underact.model.pose import Pose


def _pool(tmp_path: Path) -> Path:
    grasps = demo_grasps()
    names = {g.object.name for g in grasps}
    objects = {name: ObjectRef(name=name, source=f"builtin:{name}", sha256="ab" * 32, unit="m",
                               pose=Pose(np.array([0.0, 0.0, 0.01])),
                               center_of_mass=np.array([0.0, 0.0, -0.05]), rho=0.05, mu=0.5,
                               size_mm=np.array([50.0, 50.0, 100.0]))
               for name in names}
    records = {grasps[0].id: GraspRecord(
        quality=QualityRecord(force_closure=True, epsilon_l1=0.125, epsilon_linf=0.25),
        approach={"id": "pz_0_0_r0", "face": "pz", "mode": "fully_actuated"}),
        grasps[1].id: GraspRecord(transpose_of=grasps[0].id)}
    path = tmp_path / "pool.json"
    save_grasps(path, grasps, hand_path="hand.xml", hand_sha256="cd" * 32, objects=objects,
                records=records, provenance={"command": "underact pool generate …",
                                             "underact_version": "0", "seed": None})
    return path


def test_pool_round_trip_is_byte_identical(tmp_path: Path) -> None:
    path = _pool(tmp_path)
    first = path.read_bytes()
    pool = load_grasps(path)
    assert json.loads(first)["version"] == 2
    again = tmp_path / "again.json"
    save_grasp_set(again, pool, hand_path="hand.xml")
    assert again.read_bytes() == first
    assert pool.grasps == tuple(demo_grasps())
    record = pool.records[pool.grasps[0].id]
    assert record.quality == QualityRecord(force_closure=True, epsilon_l1=0.125,
                                           epsilon_linf=0.25)
    assert pool.records[pool.grasps[1].id].transpose_of == pool.grasps[0].id
    name = pool.grasps[0].object.name
    assert pool.objects[name].grasp_object().rho == pytest.approx(0.05)


def test_a_grasp_file_without_pool_fields_stays_version_1(tmp_path: Path) -> None:
    path = tmp_path / "grasps.json"
    save_grasps(path, demo_grasps())
    assert json.loads(path.read_text())["version"] == 1


def _mutated(tmp_path: Path, mutate: Callable[[dict[str, Any]], None]) -> Path:
    path = _pool(tmp_path)
    document = json.loads(path.read_text())
    mutate(document)
    path.write_text(json.dumps(document))
    return path


def _first_object(d: dict[str, Any]) -> dict[str, Any]:
    return next(iter(d["objects"].values()))  # type: ignore[no-any-return]


BAD: list[tuple[str, Callable[[dict[str, Any]], None], tuple[str, ...]]] = [
    ("unknown-object", lambda d: d["grasps"][0]["object"].update(name="teapot"),
     ("grasps[0]", "object.name", "'teapot'")),
    ("bad-unit", lambda d: _first_object(d).update(unit="inch"), ("unit", "'inch'")),
    ("negative-rho", lambda d: _first_object(d).update(rho=-1), ("rho", "> 0")),
    ("bad-pose", lambda d: _first_object(d)["pose"].update(quaternion=[1, 1, 0, 0]),
     ("pose", "unit norm")),
    ("quality-not-bool", lambda d: d["grasps"][0]["quality"].update(force_closure=1),
     ("quality", "force_closure", "bool")),
    ("negative-epsilon", lambda d: d["grasps"][0]["quality"].update(epsilon_l1=-0.1),
     ("epsilon_l1", "≥ 0")),
    ("typo-in-quality", lambda d: d["grasps"][0]["quality"].update(epsilon_l2=0.1),
     ("epsilon_l2", "did you mean")),
    ("pool-field-in-v1", lambda d: d.update(version=1), ("objects",)),
    ("transpose-not-str", lambda d: d["grasps"][1].update(transpose_of=3),
     ("transpose_of", "str")),
    ("transpose-of-a-missing-grasp", lambda d: d["grasps"][1].update(transpose_of="gone"),
     ("grasps[1]", "transpose_of", "'gone'", "not another grasp")),
    ("transpose-of-itself", lambda d: d["grasps"][1].update(transpose_of=d["grasps"][1]["id"]),
     ("grasps[1]", "transpose_of", "not another grasp")),
]


@pytest.mark.parametrize(("mutate", "needles"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_pool_files_name_the_file_grasp_and_field(
        tmp_path: Path, mutate: Callable[[dict[str, Any]], None],
        needles: tuple[str, ...]) -> None:
    path = _mutated(tmp_path, mutate)
    with pytest.raises(GraspFileError) as info:
        load_grasps(path)
    message = str(info.value)
    assert message.startswith(str(path))
    for needle in needles:
        assert needle in message, (needle, message)


def test_an_uncomputed_epsilon_linf_round_trips_as_null(tmp_path: Path) -> None:
    grasp = demo_grasps()[0]
    record = GraspRecord(quality=QualityRecord(force_closure=True, epsilon_l1=0.1,
                                               epsilon_linf=None))
    path = tmp_path / "pool.json"
    save_grasps(path, [grasp], records={grasp.id: record})
    assert json.loads(path.read_text())["grasps"][0]["quality"]["epsilon_linf"] is None
    assert load_grasps(path).records[grasp.id] == record
