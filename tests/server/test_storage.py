"""The SQLite storage on its own: paging, selection by state, deletion (a session's steps go
with it), uploaded robots, unknown COM values; each against values written here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.storage import SessionRecord, Storage, StoredStep


def record(session_id: str, state: str = "created", created_at: str = "t") -> SessionRecord:
    return SessionRecord(
        session_id, "inchworm", "sim", "tipi", state, "", {}, 1, 0, created_at, created_at,
        None, None, [], [],
    )  # fmt: skip


def step(k: int, com: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> StoredStep:
    return StoredStep(k, 0.1 * k, np.full(3, k), np.zeros(6), np.zeros(6), {}, np.array(com), {})


@pytest.fixture
def storage(tmp_path):
    opened = Storage(tmp_path / "db.sqlite3")
    yield opened
    opened.close()


def test_steps_page_by_offset_and_limit_in_step_order(storage):
    storage.add_session(record("s"))
    for k in (1, 2, 3, 4, 5, 6):
        storage.append_step("s", step(k), {"calls": k})
    assert [s.step for s in storage.steps("s", offset=2, limit=3)] == [3, 4, 5]
    assert [s.step for s in storage.steps("s", offset=4)] == [5, 6]
    assert storage.step_count("s") == 6
    assert storage.session("s").steps_done == 6
    np.testing.assert_array_equal(storage.step_arrays("s").step, [1, 2, 3, 4, 5, 6])


def test_an_unknown_com_reads_back_as_nan_not_zero(storage):
    storage.add_session(record("rig"))
    storage.append_step("rig", step(1, (math.nan, math.nan, math.nan)), {})
    storage.append_step("rig", step(2, (0.0, 1.5, -2.0)), {})
    first, second = storage.steps("rig")
    assert np.all(np.isnan(first.com_position_m))
    np.testing.assert_array_equal(second.com_position_m, [0.0, 1.5, -2.0])


def test_sessions_are_selected_by_state(storage):
    for session_id, state in (("a", "running"), ("b", "finished"), ("c", "queued")):
        storage.add_session(record(session_id, state))
    assert sorted(storage.session_ids_in(["running", "queued"])) == ["a", "c"]
    assert storage.session_ids_in(["failed"]) == []


def test_sessions_list_newest_first_with_the_total(storage):
    for number in range(5):
        storage.add_session(record(f"s{number}", created_at=f"2026-01-0{number + 1}"))
    page, total = storage.sessions(offset=1, limit=2)
    assert [s.id for s in page] == ["s3", "s2"] and total == 5


def test_deleting_a_session_deletes_its_steps(storage):
    storage.add_session(record("gone"))
    storage.add_session(record("kept"))
    for k in (1, 2):
        storage.append_step("gone", step(k), {})
        storage.append_step("kept", step(k), {})
    storage.delete_session("gone")
    assert storage.session("gone") is None
    assert storage.step_count("gone") == 0  # not left behind for a later session of that id
    assert storage.step_count("kept") == 2


def test_an_uploaded_robot_is_replaced_by_a_new_upload_and_deleted_once(storage):
    storage.add_robot("worm", "worm.vxa", b"first")
    storage.add_robot("worm", "worm.vxa", b"second")
    assert storage.robot_file("worm") == b"second"
    assert storage.robot_names() == ["worm"]
    assert storage.delete_robot("worm") is True
    assert storage.delete_robot("worm") is False
    assert storage.robot_file("worm") is None
