"""The personnel database (the paper's L3 personnel_db): who works here, and what they look like.

One SQLite file: `people(person_id, name, role, authorized, enrolled_at)` and
`embeddings(person_id, vector)` (float32[512] little-endian blobs, several per person: one per
enrolment photo, so a person photographed from several sides matches from any of them).
WAL journaling with synchronous=FULL: an enrolment that returned survives a power cut, and a
reader (the robot's perception loop) never blocks on a writer (the enrolment CLI).

    python -m robot_agent.memory.personnel --db PATH enroll --dataset DIR [--weights ONNX]
    python -m robot_agent.memory.personnel --db PATH list
    python -m robot_agent.memory.personnel --db PATH remove PERSON_ID
    python -m robot_agent.memory.personnel --db PATH match --dataset DIR [--threshold 0.7]
"""

from __future__ import annotations

import argparse
import json
import os
import sqlite3
import sys
import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robot_agent.perception.reid import (
    DEFAULT_WEIGHTS,
    EMBEDDING_DIM,
    ReidEncoder,
    normalise,
)
from shared.datasets import Dataset
from shared.messages import ID_PATTERN

MATCH_THRESHOLD = 0.7
"""The paper's cosine-similarity threshold for recognising an enrolled person."""

_SCHEMA = """
CREATE TABLE IF NOT EXISTS people (
    person_id   TEXT PRIMARY KEY,
    name        TEXT NOT NULL,
    role        TEXT NOT NULL,
    authorized  INTEGER NOT NULL,
    enrolled_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS embeddings (
    person_id TEXT NOT NULL REFERENCES people(person_id) ON DELETE CASCADE,
    vector    BLOB NOT NULL
);
CREATE INDEX IF NOT EXISTS embeddings_person ON embeddings(person_id);
"""


@dataclass(frozen=True)
class Person:
    person_id: str
    name: str
    role: str
    authorized: bool
    enrolled_at: float
    embeddings: int
    """How many enrolment embeddings are stored."""


@dataclass(frozen=True)
class Match:
    """The best-matching enrolled person, or person_id None (and role None) below the threshold:
    an unknown person. `similarity` is the best cosine found either way."""

    person_id: str | None
    similarity: float
    role: str | None
    authorized: bool = False


class PersonnelDatabase:
    """The personnel table and its embeddings in one SQLite file; the embeddings are also kept in
    memory (reloaded after every change) so a match is one matrix product."""

    def __init__(self, path: str | os.PathLike, encoder: ReidEncoder | None = None) -> None:
        self.path = Path(path)
        self._encoder = encoder
        self._db = sqlite3.connect(self.path, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.execute("PRAGMA foreign_keys=ON")
        self._db.executescript(_SCHEMA)
        self._load()

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> PersonnelDatabase:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def enroll(self, person_id: str, name: str, role: str,
               samples: npt.ArrayLike | Sequence[npt.NDArray[np.uint8]], authorized: bool = True) -> Person:
        """Store (or replace) a person from K >= 1 photos: uint8 RGB crops (any size, embedded by
        the database's encoder) or their (K, 512) float embeddings. Every photo's embedding is
        kept, and their normalised mean is matched too."""
        _check_id(person_id, "person_id")
        if not isinstance(name, str) or not name.strip():
            raise ValueError("name must be a non-empty string")
        _check_id(role, "role")
        vectors = _check_embeddings(self._embed(samples))
        with self._transaction():
            self._db.execute("DELETE FROM people WHERE person_id = ?", (person_id,))
            self._db.execute("INSERT INTO people VALUES (?, ?, ?, ?, ?)",
                             (person_id, name, role, int(bool(authorized)), time.time()))
            self._db.executemany("INSERT INTO embeddings VALUES (?, ?)",
                                 [(person_id, v.astype("<f4").tobytes()) for v in vectors])
        self._load()
        return self.get(person_id)

    def remove(self, person_id: str) -> None:
        """Forget a person and their embeddings (KeyError if not enrolled)."""
        _check_id(person_id, "person_id")
        with self._transaction():
            if self._db.execute("DELETE FROM people WHERE person_id = ?", (person_id,)).rowcount == 0:
                raise KeyError(f"{person_id!r} is not enrolled")
        self._load()

    def get(self, person_id: str) -> Person:
        """The enrolled person (KeyError if not enrolled)."""
        rows = self._people("WHERE p.person_id = ?", (person_id,))
        if not rows:
            raise KeyError(f"{person_id!r} is not enrolled")
        return rows[0]

    def list(self) -> list[Person]:
        return self._people("", ())

    def match(self, embedding: npt.ArrayLike, threshold: float = MATCH_THRESHOLD) -> Match:
        """The enrolled person most similar to a (512,) embedding: their best cosine over their
        individual photos and their mean; unknown (person_id None) if below `threshold`."""
        query = normalise(_check_embeddings(embedding, single=True))[0]
        if not self._ids:
            return Match(None, 0.0, None)
        sims = self._matrix @ query
        best = np.full(len(self._ids), -1.0, np.float32)
        np.maximum.at(best, self._owner, sims)
        i = int(np.argmax(best))
        similarity = float(best[i])
        if similarity < threshold:
            return Match(None, similarity, None)
        role, authorized = self._info[self._ids[i]]
        return Match(self._ids[i], similarity, role, authorized)

    # ------------------------------------------------------------ internals

    def _embed(self, samples: npt.ArrayLike | Sequence[npt.NDArray[np.uint8]]) -> npt.NDArray[Any]:
        """Photos (uint8) through the encoder (the default weights, loaded on first use); anything
        else is taken as embeddings."""
        first = samples[0] if isinstance(samples, (list, tuple)) and samples else samples
        if np.asarray(first).dtype != np.uint8:
            return np.asarray(samples)
        return self.encoder.embed(samples)

    @property
    def encoder(self) -> ReidEncoder:
        """The re-id network photos are embedded with (the default weights, loaded on first use)."""
        if self._encoder is None:
            self._encoder = ReidEncoder()
        return self._encoder

    def _transaction(self) -> _Transaction:
        """BEGIN IMMEDIATE ... COMMIT (ROLLBACK on error): a change is all or nothing."""
        self._db.execute("BEGIN IMMEDIATE")
        return _Transaction(self._db)

    def _people(self, where: str, args: tuple[Any, ...]) -> list[Person]:
        rows = self._db.execute(
            "SELECT p.person_id, p.name, p.role, p.authorized, p.enrolled_at, COUNT(e.rowid) "
            f"FROM people p LEFT JOIN embeddings e USING (person_id) {where} "
            "GROUP BY p.person_id ORDER BY p.person_id", args).fetchall()
        return [Person(r[0], r[1], r[2], bool(r[3]), r[4], r[5]) for r in rows]

    def _load(self) -> None:
        """Rebuild the in-memory matrix: each person's photos, then their mean, rows unit-norm,
        `_owner` the person index of each row."""
        vectors: dict[str, list[npt.NDArray[np.float32]]] = defaultdict(list)
        for pid, blob in self._db.execute("SELECT person_id, vector FROM embeddings ORDER BY rowid"):
            vectors[pid].append(np.frombuffer(blob, "<f4"))
        self._info = {r[0]: (r[1], bool(r[2])) for r in
                      self._db.execute("SELECT person_id, role, authorized FROM people")}
        self._ids = sorted(vectors)
        rows, owner = [], []
        for i, pid in enumerate(self._ids):
            v = normalise(np.stack(vectors[pid]))
            rows += [*v, normalise(v.mean(axis=0))]
            owner += [i] * (len(v) + 1)
        self._matrix = np.stack(rows) if rows else np.zeros((0, EMBEDDING_DIM), np.float32)
        self._owner = np.array(owner, dtype=np.int64)


class _Transaction:
    def __init__(self, db: sqlite3.Connection) -> None:
        self._db = db

    def __enter__(self) -> sqlite3.Connection:
        return self._db

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self._db.execute("COMMIT" if exc_type is None else "ROLLBACK")


def _check_id(value: object, what: str) -> None:
    if not isinstance(value, str) or not ID_PATTERN.match(value):
        raise ValueError(f"{what} {value!r} must match {ID_PATTERN.pattern}")


def _check_embeddings(embeddings: npt.ArrayLike, single: bool = False) -> npt.NDArray[np.float32]:
    """(K, 512) finite, non-zero float32 rows (one (512,) vector if `single`)."""
    v = np.asarray(embeddings)
    if not np.issubdtype(v.dtype, np.floating):
        raise ValueError(f"embeddings must be floating point, got {v.dtype}")
    if single:
        if v.shape != (EMBEDDING_DIM,):
            raise ValueError(f"embedding shape {v.shape}, expected ({EMBEDDING_DIM},)")
        v = v[None]
    elif v.ndim != 2 or v.shape[0] < 1 or v.shape[1] != EMBEDDING_DIM:
        raise ValueError(f"embeddings shape {v.shape}, expected (K >= 1, {EMBEDDING_DIM})")
    if not np.all(np.isfinite(v)):
        raise ValueError("embeddings contain NaN or infinity")
    if np.any(np.linalg.norm(v, axis=1) == 0):
        raise ValueError("an embedding is all zeros")
    return v.astype(np.float32)


# ---------------------------------------------------------------- CLI


def _enrolments(ds: Dataset) -> dict[str, tuple[str, bool, list[int]]]:
    """identity -> (role, authorized, sample indices) for every person in a reid data set with
    a role (intruders have none and are skipped)."""
    out: dict[str, tuple[str, bool, list[int]]] = {}
    for i, lab in enumerate(ds.labels):
        if lab.get("role"):
            out.setdefault(str(lab["identity"]), (str(lab["role"]), bool(lab.get("authorized")), []))[2].append(i)
    return out


def enroll_dataset(db: PersonnelDatabase, ds: Dataset) -> dict[str, Any]:
    """Enrol every person with a role in a reid data set (the roster's photos), named by identity."""
    people = _enrolments(ds)
    if not people:
        raise ValueError(f"{ds.root}: no person with a role to enrol (intruders only?)")
    for pid, (role, authorized, idx) in sorted(people.items()):
        db.enroll(pid, pid, role, ds.arrays["crops"][idx], authorized)
    return {"enrolled": sorted(people), "photos": sum(len(p[2]) for p in people.values())}


def _cmd_enroll(db: PersonnelDatabase, args: argparse.Namespace) -> dict[str, Any]:
    return enroll_dataset(db, Dataset(args.dataset, "reid"))


def _cmd_match(db: PersonnelDatabase, args: argparse.Namespace) -> dict[str, Any]:
    """Score the database on a reid data set: an enrolled person must match themself, anyone
    else (an intruder, a stranger) must come back unknown."""
    ds = Dataset(args.dataset, "reid")
    enrolled = {p.person_id for p in db.list()}
    emb = db.encoder.embed(ds.arrays["crops"])
    known_ok = known = stranger_ok = strangers = 0
    for lab, e in zip(ds.labels, emb):
        m = db.match(e, args.threshold)
        if str(lab["identity"]) in enrolled:
            known += 1
            known_ok += m.person_id == str(lab["identity"])
        else:
            strangers += 1
            stranger_ok += m.person_id is None
    rate = lambda a, b: round(a / b, 4) if b else None
    return {"samples": len(ds), "enrolled_recognised": rate(known_ok, known), "enrolled_samples": known,
            "strangers_rejected": rate(stranger_ok, strangers), "stranger_samples": strangers,
            "accuracy": rate(known_ok + stranger_ok, known + strangers), "threshold": args.threshold}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m robot_agent.memory.personnel",
                                 description="The robot's personnel database (SQLite).")
    ap.add_argument("--db", type=Path, required=True, help="the SQLite file (created if missing)")
    sub = ap.add_subparsers(dest="command", required=True)
    for name, text in (("enroll", "enrol every person with a role in a reid data set (e.g. --roster)"),
                       ("match", "recognition rates of the database on a reid data set")):
        p = sub.add_parser(name, help=text)
        p.add_argument("--dataset", type=Path, required=True)
        p.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS, help="re-id ONNX weights")
        if name == "match":
            p.add_argument("--threshold", type=float, default=MATCH_THRESHOLD)
    sub.add_parser("list", help="the enrolled people, one JSON object a line")
    sub.add_parser("remove", help="forget a person").add_argument("person_id")
    args = ap.parse_args(argv)
    if not args.db.parent.is_dir():
        ap.exit(2, f"error: {args.db.parent} is not a directory\n")
    try:
        encoder = ReidEncoder(args.weights) if args.command in ("enroll", "match") else None
        with PersonnelDatabase(args.db, encoder) as db:
            if args.command == "list":
                for p in db.list():
                    print(json.dumps(p.__dict__))
            elif args.command == "remove":
                db.remove(args.person_id)
                print(f"removed {args.person_id}")
            else:
                handler = _cmd_enroll if args.command == "enroll" else _cmd_match
                print(json.dumps(handler(db, args), indent=1))
    except (ValueError, FileNotFoundError, sqlite3.DatabaseError) as exc:
        ap.exit(2, f"error: {exc}\n")
    except KeyError as exc:
        ap.exit(2, f"error: {exc.args[0]}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
