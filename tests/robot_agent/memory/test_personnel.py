"""The personnel database: a real SQLite file, input checks, the CLI, and recognition of
rendered workers against intruders with the committed re-id weights."""

import json
import sqlite3
import subprocess
import sys

import numpy as np
import pytest

from robot_agent.memory.personnel import MATCH_THRESHOLD, PersonnelDatabase
from robot_agent.perception.reid import EMBEDDING_DIM, ReidEncoder
from shared.datasets import Dataset
from tests.support.procs import REPO
from tests.support.reid_data import ENROL, QUERY, render_reid


def unit(rng, n=1):
    v = rng.normal(size=(n, EMBEDDING_DIM)).astype(np.float32)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def cli(db, *args):
    return subprocess.run([sys.executable, "-m", "robot_agent.memory.personnel", "--db", str(db), *args],
                          cwd=REPO, capture_output=True, text=True, timeout=60)


def test_enrol_match_remove_and_survive_reopening(tmp_path):
    rng = np.random.default_rng(0)
    alice, bob = unit(rng, 3), unit(rng, 2)
    path = tmp_path / "people.db"
    with PersonnelDatabase(path) as db:
        p = db.enroll("emp_001", "A. Novak", "machine_operator", alice)
        assert (p.person_id, p.role, p.authorized, p.embeddings) == ("emp_001", "machine_operator", True, 3)
        db.enroll("emp_002", "B. Okafor", "electrician", bob, authorized=False)
        assert db._db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert db._db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    with PersonnelDatabase(path) as db:  # a fresh process's view: everything from the file
        assert [p.person_id for p in db.list()] == ["emp_001", "emp_002"]
        m = db.match(alice[1] + 0.1 * unit(rng)[0])
        assert (m.person_id, m.role, m.authorized) == ("emp_001", "machine_operator", True)
        assert m.similarity >= MATCH_THRESHOLD
        assert db.match(bob[0]).authorized is False
        stranger = db.match(unit(rng)[0])
        assert (stranger.person_id, stranger.role) == (None, None) and stranger.similarity < MATCH_THRESHOLD
        db.enroll("emp_001", "A. Novak", "safety_officer", alice[:1])  # re-enrolment replaces
        assert (db.get("emp_001").role, db.get("emp_001").embeddings) == ("safety_officer", 1)
        db.remove("emp_002")
        with pytest.raises(KeyError):
            db.get("emp_002")
        with pytest.raises(KeyError):
            db.remove("emp_002")
    rows = sqlite3.connect(path).execute("SELECT COUNT(*) FROM embeddings").fetchone()[0]
    assert rows == 1  # emp_002's embeddings went with them


def test_empty_database_knows_nobody(tmp_path):
    with PersonnelDatabase(tmp_path / "p.db") as db:
        assert db.match(unit(np.random.default_rng(1))[0]).person_id is None


@pytest.mark.parametrize("kwargs, message", [
    ({"person_id": "bad id"}, "person_id"),
    ({"person_id": "a/b"}, "person_id"),
    ({"name": " "}, "name"),
    ({"role": ""}, "role"),
    ({"samples": np.zeros((2, 128), np.float32)}, "shape"),
    ({"samples": np.zeros((0, EMBEDDING_DIM), np.float32)}, "shape"),
    ({"samples": np.full((1, EMBEDDING_DIM), np.nan, np.float32)}, "NaN"),
    ({"samples": np.zeros((1, EMBEDDING_DIM), np.float32)}, "zeros"),
    ({"samples": np.ones((1, EMBEDDING_DIM), np.int64)}, "floating"),
])
def test_enrol_rejects_bad_input_and_stores_nothing(tmp_path, kwargs, message):
    args = {"person_id": "emp_009", "name": "X", "role": "it_admin",
            "samples": unit(np.random.default_rng(2)), **kwargs}
    with PersonnelDatabase(tmp_path / "p.db") as db:
        with pytest.raises(ValueError, match=message):
            db.enroll(**args)
        assert db.list() == []


def test_match_rejects_bad_embeddings(tmp_path):
    with PersonnelDatabase(tmp_path / "p.db") as db:
        for bad in (np.ones((2, EMBEDDING_DIM)), np.ones(EMBEDDING_DIM - 1), np.full(EMBEDDING_DIM, np.inf)):
            with pytest.raises(ValueError):
                db.match(bad)


@pytest.fixture(scope="module")
def roster(tmp_path_factory):
    base = tmp_path_factory.getbasetemp()
    return render_reid(base, ENROL), render_reid(base, QUERY)


def test_enrolled_workers_recognised_from_other_views_and_intruders_not(tmp_path, roster):
    enrol_dir, query_dir = roster
    db_path = tmp_path / "people.db"
    r = cli(db_path, "enroll", "--dataset", str(enrol_dir))
    assert r.returncode == 0, r.stderr
    assert len(json.loads(r.stdout)["enrolled"]) == 8

    query = Dataset(query_dir, "reid")
    emb = ReidEncoder().embed(query.arrays["crops"])
    with PersonnelDatabase(db_path) as db:
        assert {p.person_id for p in db.list()} == {lab["identity"] for lab in query.labels if lab["role"]}
        matches = [db.match(e) for e in emb]
    workers = [(m, lab) for m, lab in zip(matches, query.labels) if lab["role"]]
    recognised = [m.person_id == lab["identity"] and m.role == lab["role"] and m.similarity >= MATCH_THRESHOLD
                  for m, lab in workers]
    assert np.mean(recognised) >= 0.9, np.mean(recognised)
    # At the paper's 0.7 intruders (street clothes, no helmet or vest) are rejected: 14 of these
    # 16 crops (the other two score 0.70-0.71 to emp_001, enrolled here from only 4 photos);
    # 0.986 of 576 intruder crops on held-out seeds with 8 photos each (weights/README.md).
    intruders = [e for e, lab in zip(emb, query.labels) if not lab["role"]]
    assert len(intruders) == 16
    with PersonnelDatabase(db_path) as db:
        assert np.mean([db.match(e).person_id is None for e in intruders]) >= 0.85

    r = cli(db_path, "match", "--dataset", str(query_dir))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["threshold"] == MATCH_THRESHOLD == 0.7
    assert out["strangers_rejected"] >= 0.85 and out["enrolled_recognised"] >= 0.9


def test_cli_list_remove_and_errors(tmp_path, roster):
    db = tmp_path / "people.db"
    assert cli(db, "enroll", "--dataset", str(roster[0])).returncode == 0
    listed = [json.loads(line) for line in cli(db, "list").stdout.splitlines()]
    assert len(listed) == 8 and listed[0]["embeddings"] == 4
    assert cli(db, "remove", "emp_003").returncode == 0
    assert "emp_003" not in cli(db, "list").stdout
    for args, message in ((("remove", "emp_003"), "not enrolled"),
                          (("remove", "no/such"), "person_id"),
                          (("enroll", "--dataset", str(tmp_path / "nowhere")), "not a data set"),
                          (("enroll", "--dataset", str(roster[0]), "--weights", str(tmp_path / "x.onnx")),
                           "not found")):
        r = cli(db, *args)
        assert r.returncode == 2 and message in r.stderr, (args, r.stderr)
    r = cli(tmp_path / "missing_dir" / "p.db", "list")
    assert r.returncode == 2 and "not a directory" in r.stderr
