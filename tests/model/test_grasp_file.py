"""The grasp file: round trip, defaults, hand path, validation messages, atomic writes."""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import underact
from underact.atomic import write_json_atomic, write_text_atomic
from underact.model.grasp_file import load_grasps, save_grasps, sha256_file

# ----------------------------------------------------------------------------- helpers


def _contact(**overrides: Any) -> dict[str, Any]:
    item: dict[str, Any] = {"body": "left_2", "point": [0.01, 0.0, -0.04],
                            "normal": [0.6, 0.0, 0.8], "mu": 0.5}
    item.update(overrides)
    return item


def _grasp(grasp_id: str) -> dict[str, Any]:
    return {
        "id": grasp_id,
        "base_pose": {"position": [0.0, 0.0, 0.1], "quaternion": [1.0, 0.0, 0.0, 0.0]},
        "joints": {"j1": 0.3, "j2": 0.5},
        "object": {"name": "ball", "center_of_mass": [0.0, 0.0, -0.03], "rho": 0.02},
        "contacts": [_contact(), _contact(body="right_2", normal=[-0.6, 0.0, 0.8])],
    }


def _document() -> dict[str, Any]:
    """A valid two-grasp document; the tests corrupt grasps[1] (id 'g1')."""
    return {"format": "underact.grasps", "version": 1, "grasps": [_grasp("g0"), _grasp("g1")]}


def _write(path: Path, document: Any) -> Path:
    # json.dumps writes NaN / Infinity tokens raw (allow_nan defaults to True)
    path.write_text(json.dumps(document, indent=1), encoding="utf-8")
    return path


def _bad_contact(**fields: Any) -> Callable[[dict[str, Any]], None]:
    def mutate(doc: dict[str, Any]) -> None:
        doc["grasps"][1]["contacts"][1].update(fields)
    return mutate


def _bad_grasp(mutate_grasp: Callable[[dict[str, Any]], None]) -> Callable[[dict[str, Any]],
                                                                           None]:
    def mutate(doc: dict[str, Any]) -> None:
        mutate_grasp(doc["grasps"][1])
    return mutate


GRASP = "grasps[1] (id 'g1')"
CONTACT = f"{GRASP}.contacts[1]"

# (case id, mutation of a valid document, substrings the message must contain besides the path)
BAD_FILES: list[tuple[str, Callable[[dict[str, Any]], None], tuple[str, ...]]] = [
    ("wrong-format", lambda d: d.update(format="underact.pool"), ("format", "'underact.pool'")),
    ("wrong-version", lambda d: d.update(version=3), ("version", "3")),
    ("missing-grasps", lambda d: d.pop("grasps"), ("'grasps'",)),
    ("duplicate-ids", _bad_grasp(lambda g: g.update(id="g0")), ("grasps[1]", "'g0'",
                                                                "duplicate")),
    ("missing-contacts", _bad_grasp(lambda g: g.pop("contacts")), (GRASP, "'contacts'")),
    ("empty-contacts", _bad_grasp(lambda g: g.update(contacts=[])), (f"{GRASP}.contacts",)),
    ("nan-point", _bad_contact(point=[math.nan, 0.0, 0.0]), (CONTACT, "point")),
    ("inf-point", _bad_contact(point=[0.0, math.inf, 0.0]), (CONTACT, "point")),
    ("non-numeric-point", _bad_contact(point=["a", 0.0, 0.0]), (f"{CONTACT}.point",)),
    ("bool-point", _bad_contact(point=[True, 0.0, 0.0]), (f"{CONTACT}.point",)),
    ("point-two-numbers", _bad_contact(point=[0.0, 0.0]), (f"{CONTACT}.point", "3")),
    ("normal-norm-0", _bad_contact(normal=[0.0, 0.0, 0.0]), (CONTACT, "normal", "norm 0")),
    ("normal-norm-2", _bad_contact(normal=[0.0, 0.0, 2.0]), (CONTACT, "normal", "norm 2")),
    ("normal-two-numbers", _bad_contact(normal=[0.0, 1.0]), (f"{CONTACT}.normal",)),
    ("nan-normal", _bad_contact(normal=[math.nan, 0.0, 1.0]), (CONTACT, "normal")),
    ("negative-mu", _bad_contact(mu=-0.1), (CONTACT, "mu")),
    ("nan-mu", _bad_contact(mu=math.nan), (CONTACT, "mu")),
    ("string-mu", _bad_contact(mu="0.5"), (f"{CONTACT}.mu",)),
    ("missing-body", _bad_grasp(lambda g: g["contacts"][1].pop("body")), (CONTACT, "'body'")),
    ("bad-contact-type", _bad_contact(type="sticky"), (f"{CONTACT}.type", "'sticky'")),
    ("torsional-mu-on-point", _bad_contact(torsional_mu=0.004), (CONTACT, "torsional_mu")),
    ("soft-without-torsional-mu", _bad_contact(type="soft"), (f"{CONTACT}.torsional_mu",
                                                              "soft")),
    ("empty-id", _bad_grasp(lambda g: g.update(id=" ")), ("grasps[1].id", "empty")),
    ("rho-zero", _bad_grasp(lambda g: g["object"].update(rho=0.0)), (f"{GRASP}.object",
                                                                     "rho")),
    ("rho-negative", _bad_grasp(lambda g: g["object"].update(rho=-0.02)), (f"{GRASP}.object",
                                                                           "rho")),
    ("nan-center", _bad_grasp(lambda g: g["object"].update(center_of_mass=[0.0, math.nan,
                                                                           0.0])),
     (f"{GRASP}.object", "center_of_mass")),
    ("non-unit-quaternion", _bad_grasp(lambda g: g["base_pose"].update(
        quaternion=[1.0, 0.0, 0.0, 1.0])), (f"{GRASP}.base_pose", "quaternion")),
    ("quaternion-three-numbers", _bad_grasp(lambda g: g["base_pose"].update(
        quaternion=[1.0, 0.0, 0.0])), (f"{GRASP}.base_pose.quaternion",)),
    ("joint-value-string", _bad_grasp(lambda g: g["joints"].update(j2="0.5")),
     (f"{GRASP}.joints.j2",)),
    ("joint-value-nan", _bad_grasp(lambda g: g["joints"].update(j2=math.nan)), (GRASP, "j2")),
    ("joints-not-object", _bad_grasp(lambda g: g.update(joints=[0.3, 0.5])),
     (f"{GRASP}.joints",)),
]


# ----------------------------------------------------------------------------- validation


def test_a_key_given_twice_is_refused_not_silently_overridden(tmp_path: Path) -> None:
    text = json.dumps(_document(), indent=1).replace('"mu": 0.5', '"mu": 0.5, "mu": 5.0', 1)
    assert text.count('"mu": 5.0') == 1  # the mutation happened
    path = tmp_path / "twice.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(underact.GraspFileError, match=r"twice.json: the key 'mu' appears twice"):
        load_grasps(path)


def test_the_valid_document_loads(tmp_path: Path) -> None:
    """Precondition of the table below: only the corruption makes a file bad."""
    grasps = load_grasps(_write(tmp_path / "ok.json", _document()))
    assert [g.id for g in grasps.grasps] == ["g0", "g1"]
    assert grasps.hand_path is None


@pytest.mark.parametrize(("mutate", "expected"), [case[1:] for case in BAD_FILES],
                         ids=[case[0] for case in BAD_FILES])
def test_bad_file_raises_grasp_file_error_naming_file_grasp_and_field(
        tmp_path: Path, mutate: Callable[[dict[str, Any]], None],
        expected: tuple[str, ...]) -> None:
    document = _document()
    mutate(document)
    path = _write(tmp_path / "bad grasps.json", document)
    with pytest.raises(underact.GraspFileError) as info:
        load_grasps(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    for part in expected:
        assert part in message, f"{part!r} not in {message!r}"
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, underact.UnderactError)


def test_nan_is_written_raw_in_the_nan_cases(tmp_path: Path) -> None:
    """The NaN cases above test the loader, not the writer: the file holds the NaN token."""
    document = _document()
    _bad_contact(point=[math.nan, 0.0, 0.0])(document)
    text = _write(tmp_path / "nan.json", document).read_text()
    assert "NaN" in text


def test_invalid_json_reports_line_and_column(tmp_path: Path) -> None:
    text = json.dumps(_document(), indent=2).replace('"version": 1,', '"version": 1,,', 1)
    path = tmp_path / "broken.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(json.JSONDecodeError) as reference:  # the stdlib's own position
        json.loads(text)
    line = text[:reference.value.pos].count("\n") + 1
    assert line == text.splitlines().index('  "version": 1,,') + 1
    with pytest.raises(underact.GraspFileError) as info:
        load_grasps(path)
    message = str(info.value)
    assert str(path) in message
    assert f"line {line}" in message
    assert f"column {reference.value.colno}" in message


def test_top_level_array_is_rejected(tmp_path: Path) -> None:
    path = _write(tmp_path / "list.json", [_grasp("g0")])
    with pytest.raises(underact.GraspFileError, match="object") as info:
        load_grasps(path)
    assert str(path) in str(info.value)


def test_missing_file_is_a_grasp_file_error(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.json"
    with pytest.raises(underact.GraspFileError, match="not found") as info:
        load_grasps(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("version", [True, "1", None, [1]], ids=repr)
def test_version_must_be_the_integer_1(tmp_path: Path, version: object) -> None:
    """In Python ``True == 1``: a boolean must not pass for version 1."""
    document = _document()
    document["version"] = version
    with pytest.raises(underact.GraspFileError, match="version"):
        load_grasps(_write(tmp_path / "bool.json", document))


def test_grasp_error_before_id_names_the_index(tmp_path: Path) -> None:
    document = _document()
    del document["grasps"][1]["id"]
    path = _write(tmp_path / "noid.json", document)
    with pytest.raises(underact.GraspFileError) as info:
        load_grasps(path)
    assert "grasps[1]" in str(info.value)
    assert "'id'" in str(info.value)


# ----------------------------------------------------------------------------- contact_defaults


def test_contact_defaults_fill_missing_fields_and_contacts_override(tmp_path: Path) -> None:
    document = _document()
    document["contact_defaults"] = {"mu": 0.7, "type": "soft", "torsional_mu": 0.004,
                                    "body": "palm"}
    contacts = document["grasps"][0]["contacts"]
    contacts[0] = {"point": [0.0, 0.0, -0.01], "normal": [0.0, 0.0, -1.0]}  # all defaults
    contacts[1] = _contact(mu=0.2, type="point", torsional_mu=0.0)  # overrides every default
    grasp = load_grasps(_write(tmp_path / "defaults.json", document))[0]
    first, second = grasp.contacts
    assert (first.body, first.mu, first.type, first.torsional_mu) == (
        "palm", 0.7, underact.ContactType.SOFT, 0.004)
    assert first.normal.tolist() == [0.0, 0.0, -1.0]
    assert (second.body, second.mu, second.type, second.torsional_mu) == (
        "left_2", 0.2, underact.ContactType.POINT, 0.0)


def test_contact_defaults_apply_to_every_grasp(tmp_path: Path) -> None:
    document = _document()
    document["contact_defaults"] = {"mu": 0.9}
    for grasp in document["grasps"]:
        for contact in grasp["contacts"]:
            del contact["mu"]
    grasps = load_grasps(_write(tmp_path / "mu.json", document))
    assert [c.mu for g in grasps.grasps for c in g.contacts] == [0.9] * 4


def test_missing_field_without_default_is_still_an_error(tmp_path: Path) -> None:
    document = _document()
    document["contact_defaults"] = {"mu": 0.9}
    del document["grasps"][1]["contacts"][1]["normal"]
    with pytest.raises(underact.GraspFileError) as info:
        load_grasps(_write(tmp_path / "nonormal.json", document))
    assert CONTACT in str(info.value)
    assert "'normal'" in str(info.value)


def test_contact_defaults_must_be_an_object(tmp_path: Path) -> None:
    document = _document()
    document["contact_defaults"] = [0.5]
    with pytest.raises(underact.GraspFileError, match="contact_defaults"):
        load_grasps(_write(tmp_path / "defaults.json", document))


# ----------------------------------------------------------------------------- hand path


def test_relative_hand_path_resolves_against_the_grasp_file_folder(tmp_path: Path) -> None:
    (tmp_path / "grasps").mkdir()
    document = _document()
    document["hand"] = {"path": "../hands/gripper.xml", "sha256": "0" * 64}
    grasps = load_grasps(_write(tmp_path / "grasps" / "set.json", document))
    assert grasps.hand_path == (tmp_path / "hands" / "gripper.xml").resolve()
    assert grasps.hand_path is not None and grasps.hand_path.is_absolute()
    assert grasps.hand_sha256 == "0" * 64


def test_relative_hand_path_with_a_relative_grasp_file_path(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "sub").mkdir()
    document = _document()
    document["hand"] = {"path": "hand.xml"}
    _write(tmp_path / "sub" / "set.json", document)
    monkeypatch.chdir(tmp_path)
    grasps = load_grasps(Path("sub") / "set.json")
    assert grasps.hand_path == (tmp_path / "sub" / "hand.xml").resolve()


def test_absolute_hand_path_is_kept(tmp_path: Path) -> None:
    hand = (tmp_path / "elsewhere" / "hand.xml").resolve()
    document = _document()
    document["hand"] = {"path": str(hand)}
    grasps = load_grasps(_write(tmp_path / "set.json", document))
    assert grasps.hand_path == hand


def test_sha256_file_matches_hashlib(tmp_path: Path) -> None:
    path = tmp_path / "blob.bin"
    payload = bytes(range(256)) * 3
    path.write_bytes(payload)
    assert sha256_file(path) == hashlib.sha256(payload).hexdigest()


# ----------------------------------------------------------------------------- round trip


def _custom_grasp() -> underact.Grasp:
    """Exactly representable unit vectors, so that renormalisation cannot touch them."""
    contacts = (
        underact.Contact(body="left_2", point=[0.0125, 0.0, -0.05], normal=[0.6, 0.0, 0.8],
                         mu=0.5),
        underact.Contact(body="right_2", point=[-0.0125, 0.0, -0.05], normal=[-0.6, 0.0, 0.8],
                         mu=0.25, type=underact.ContactType.SOFT, torsional_mu=0.003),
        underact.Contact(body="palm", point=[0.0, 0.0, -0.005], normal=[0.0, 0.0, -1.0],
                         mu=0.0),
    )
    return underact.Grasp(
        id="custom", joint_values={"left_j1": 0.25, "left_j2": 1.5, "right_j1": 0.0,
                                   "right_j2": -0.125},
        object=underact.GraspObject(name="cylinder", center_of_mass=[0.0, 0.0, -0.03],
                                    rho=0.0375),
        contacts=contacts,
        base_pose=underact.Pose([0.1, -0.2, 0.3], [0.0, 0.0, 0.0, 1.0]))


def _assert_same_grasp(loaded: underact.Grasp, original: underact.Grasp) -> None:
    assert loaded.id == original.id
    assert dict(loaded.joint_values) == dict(original.joint_values)
    assert list(loaded.joint_values) == list(original.joint_values)
    assert loaded.object.name == original.object.name
    assert loaded.object.rho == original.object.rho
    np.testing.assert_array_equal(loaded.object.center_of_mass, original.object.center_of_mass)
    np.testing.assert_array_equal(loaded.base_pose.position, original.base_pose.position)
    np.testing.assert_array_equal(loaded.base_pose.quaternion, original.base_pose.quaternion)
    assert len(loaded.contacts) == len(original.contacts)
    for a, b in zip(loaded.contacts, original.contacts, strict=True):
        assert (a.body, a.mu, a.type, a.torsional_mu) == (b.body, b.mu, b.type, b.torsional_mu)
        np.testing.assert_array_equal(a.point, b.point)
        np.testing.assert_array_equal(a.normal, b.normal)


def test_round_trip_is_byte_identical_and_keeps_values(tmp_path: Path) -> None:
    _, demo = underact.load_demo()
    originals = [*demo, _custom_grasp()]
    first, second = tmp_path / "first.json", tmp_path / "second.json"
    metadata = {"source": "test", "seed": 7, "nested": {"ok": [1, 2]}}
    save_grasps(first, originals, hand_path="hand.xml", hand_sha256="ab" * 32,
                metadata=metadata)
    loaded = load_grasps(first)
    assert loaded.hand_path == (first.parent / "hand.xml").resolve()
    assert loaded.hand_sha256 == "ab" * 32
    assert dict(loaded.metadata) == metadata
    assert len(loaded) == len(originals)
    for got, want in zip(loaded.grasps, originals, strict=True):
        _assert_same_grasp(got, want)
    assert loaded.hand_path is not None
    save_grasps(second, loaded.grasps,
                hand_path=os.path.relpath(loaded.hand_path, second.parent),
                hand_sha256=loaded.hand_sha256, metadata=loaded.metadata)
    assert second.read_bytes() == first.read_bytes()


def test_saved_file_is_the_documented_format(tmp_path: Path) -> None:
    path = tmp_path / "grasps.json"
    save_grasps(path, [_custom_grasp()])
    document = json.loads(path.read_text(encoding="utf-8"))
    assert document["format"] == "underact.grasps"
    assert document["version"] == 1
    assert "hand" not in document
    (grasp,) = document["grasps"]
    assert grasp["id"] == "custom"
    assert grasp["joints"] == {"left_j1": 0.25, "left_j2": 1.5, "right_j1": 0.0,
                               "right_j2": -0.125}
    assert grasp["object"] == {"name": "cylinder", "center_of_mass": [0.0, 0.0, -0.03],
                               "rho": 0.0375}
    assert grasp["base_pose"] == {"position": [0.1, -0.2, 0.3],
                                  "quaternion": [0.0, 0.0, 0.0, 1.0]}
    soft = grasp["contacts"][1]
    assert (soft["body"], soft["point"], soft["normal"], soft["mu"], soft["type"],
            soft["torsional_mu"]) == ("right_2", [-0.0125, 0.0, -0.05], [-0.6, 0.0, 0.8], 0.25,
                                      "soft", 0.003)
    assert grasp["contacts"][0].get("type", "point") == "point"


def _random_grasps(rng: np.random.Generator, count: int, contacts: int) -> list[underact.Grasp]:
    grasps = []
    for index in range(count):
        normals = rng.normal(size=(contacts, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        normals[::2] *= 1.0005  # accepted (within NORMAL_UNIT_TOL) and renormalised once
        quaternion = rng.normal(size=4)
        quaternion /= np.linalg.norm(quaternion)
        grasps.append(underact.Grasp(
            id=f"g{index}", joint_values={"j": float(rng.uniform(0, 1))},
            object=underact.GraspObject(name="o", center_of_mass=rng.normal(size=3) * 0.01,
                                        rho=0.02),
            contacts=tuple(underact.Contact(body="b", point=p, normal=n, mu=0.5)
                           for p, n in zip(rng.normal(size=(contacts, 3)) * 0.01, normals,
                                           strict=True)),
            base_pose=underact.Pose(rng.normal(size=3) * 0.1, quaternion)))
    return grasps


def test_round_trip_is_byte_identical_for_generic_unit_vectors(
        tmp_path: Path, rng: np.random.Generator) -> None:
    """x/|x| is not idempotent in floating point (about 2% of generic unit vectors move by an
    ulp when renormalised again), so a loader that always renormalises drifts on every load."""
    originals = _random_grasps(rng, count=20, contacts=10)
    assert all(abs(np.linalg.norm(c.normal) - 1.0) < 1e-12 for g in originals
               for c in g.contacts)
    first, second = tmp_path / "a.json", tmp_path / "b.json"
    save_grasps(first, originals)
    loaded = load_grasps(first)
    save_grasps(second, loaded.grasps)
    for got, want in zip(loaded.grasps, originals, strict=True):
        _assert_same_grasp(got, want)
    assert second.read_bytes() == first.read_bytes()


# ----------------------------------------------------------------------------- atomic writes


def test_write_json_atomic_keeps_old_file_when_serialisation_fails(tmp_path: Path) -> None:
    path = tmp_path / "doc.json"
    path.write_text('{"old": true}\n', encoding="utf-8")
    with pytest.raises(ValueError):
        write_json_atomic(path, {"value": float("nan")})
    assert path.read_text(encoding="utf-8") == '{"old": true}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["doc.json"]


def test_write_text_atomic_keeps_old_file_when_writing_fails(tmp_path: Path) -> None:
    """Failure after the temporary file exists (a lone surrogate cannot be UTF-8 encoded)."""
    path = tmp_path / "doc.txt"
    path.write_text("old\n", encoding="utf-8")
    with pytest.raises(UnicodeEncodeError):
        write_text_atomic(path, "new \ud800 text\n")
    assert path.read_text(encoding="utf-8") == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["doc.txt"]


def test_write_json_atomic_replaces_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "doc.json"
    path.write_text("old\n", encoding="utf-8")
    write_json_atomic(path, {"a": [1, 2.5]})
    assert json.loads(path.read_text(encoding="utf-8")) == {"a": [1, 2.5]}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["doc.json"]


def test_save_grasps_keeps_old_file_when_metadata_cannot_be_serialised(tmp_path: Path) -> None:
    path = tmp_path / "grasps.json"
    save_grasps(path, [_custom_grasp()])
    before = path.read_bytes()
    with pytest.raises(ValueError):
        save_grasps(path, [_custom_grasp()], metadata={"bad": float("inf")})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grasps.json"]



def test_unknown_fields_are_rejected_with_a_suggestion(tmp_path):
    import json

    from underact.model.demo import demo_grasps
    from underact.model.grasp_file import save_grasps

    path = tmp_path / "g.json"
    save_grasps(path, demo_grasps())
    document = json.loads(path.read_text())
    document["grasps"][1]["contacts"][0]["torsional_m"] = 0.01
    path.write_text(json.dumps(document))
    with pytest.raises(underact.GraspFileError) as info:
        underact.load_grasps(path)
    message = str(info.value)
    assert "grasps[1] (id 'fingertip_pinch').contacts[0]" in message
    assert "'torsional_m'" in message and "did you mean 'torsional_mu'" in message


def test_grasps_and_actuation_modes_pickle_and_compare_by_value():
    import pickle

    from underact.model.demo import demo_grasps

    grasps = demo_grasps()
    for grasp in grasps:
        clone = pickle.loads(pickle.dumps(grasp))
        assert clone == grasp and clone is not grasp
        assert dict(clone.joint_values) == dict(grasp.joint_values)
    assert grasps[0] != grasps[1]
    moved = underact.Contact(body="palm", point=[0, 0, 1e-9], normal=[0, 0, -1], mu=0.5)
    assert moved != underact.Contact(body="palm", point=[0, 0, 0], normal=[0, 0, -1], mu=0.5)
    for mode in (underact.GivenTension({"hand": 3.0}), underact.TotalTension(2.0),
                 underact.TensionBounds(lower={"hand": 1.0}, upper={"hand": 4.0})):
        assert pickle.loads(pickle.dumps(mode)) == mode
