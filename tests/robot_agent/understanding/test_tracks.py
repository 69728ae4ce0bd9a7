"""MultiTracker on synthetic scans (walking, crossing, clutter) and fuse across two robots."""

from __future__ import annotations

import numpy as np
import pytest

from robot_agent.understanding.tracks import (
    MultiTracker,
    Observation,
    Track,
    TrackerConfig,
    fuse,
)

DT = 0.5


def _person(x: float, y: float, **attributes: float | str) -> Observation:
    return Observation("person", (x, y), std=0.1, attributes=attributes)


def test_a_walking_person_keeps_its_id_through_missed_detections() -> None:
    rng = np.random.default_rng(0)
    tracker = MultiTracker("g1_a")
    ids = set()
    for k in range(30):
        t = k * DT
        seen = k not in (12, 13, 14)  # occluded for 1.5 s
        scan = [_person(1.0 * t + rng.normal(0, 0.05), 2.0 + rng.normal(0, 0.05), identity="alice")] if seen else []
        ids |= {tr.track_id for tr in tracker.update(t, scan)}
    (track,) = tracker.tracks()
    assert ids == {"g1_a-person-0"} and track.track_id == "g1_a-person-0"
    assert track.velocity == pytest.approx((1.0, 0.0), abs=0.15)
    assert track.position == pytest.approx((29 * DT, 2.0), abs=0.2)
    assert track.attributes["identity"] == "alice" and track.hits == 27


def test_two_people_crossing_keep_their_ids() -> None:
    rng = np.random.default_rng(1)
    tracker = MultiTracker("g1_a")
    for k in range(21):
        t = k * DT
        scan = [_person(t + rng.normal(0, 0.05), t + rng.normal(0, 0.05), name="a"),
                _person(t + rng.normal(0, 0.05), 10.0 - t + rng.normal(0, 0.05), name="b")]
        tracker.update(t, scan[::-1] if k % 2 else scan)  # the detector's order means nothing
        if k == 6:
            before = {tr.track_id: tr.attributes["name"] for tr in tracker.tracks()}
    after = {tr.track_id: tr for tr in tracker.tracks()}  # crossed at t = 5, now at t = 10
    assert set(after) == set(before) and len(after) == 2
    for track_id, name in before.items():
        assert after[track_id].position[1] == pytest.approx(10.0 if name == "a" else 0.0, abs=0.3)
        assert after[track_id].attributes["name"] == name


def test_a_spurious_detection_never_confirms_and_is_dropped() -> None:
    tracker = MultiTracker("g1_a")
    fire = Observation("fire", (5.0, 5.0), attributes={"severity": 0.02})
    for k in range(10):
        scan = [fire] + ([Observation("smoke", (1.0, 8.0))] if k == 3 else [])
        confirmed = tracker.update(k * DT, scan)
        assert all(tr.kind == "fire" for tr in confirmed)
    assert [tr.kind for tr in tracker.tracks(include_tentative=True)] == ["fire"]
    assert tracker.tracks()[0].attributes["severity"] == 0.02


def test_m_of_n_confirmation_and_deletion_after_misses() -> None:
    tracker = MultiTracker("g1_a", TrackerConfig(confirm_hits=2, confirm_scans=3, max_misses=2))
    fire = Observation("fire", (5.0, 5.0))
    assert tracker.update(0.0, [fire]) == [] and tracker.update(0.5, []) == []
    assert len(tracker.update(1.0, [fire])) == 1  # 2 of 3
    tracker.update(1.5, [])
    assert tracker.update(2.0, []) == [] and tracker.tracks(include_tentative=True) == []


def _fire_track(source: str, xy: tuple[float, float], var: float, t: float = 10.0, first: float = 0.0,
                kind: str = "fire", severity: float = 0.05) -> Track:
    tracker = MultiTracker(source)
    for k in range(int(t / DT) + 1):
        tracker.update(first + k * DT, [Observation(kind, xy, std=var ** 0.5, attributes={"severity": severity})])
    (track,) = tracker.tracks()
    return track


def test_two_robots_seeing_one_fire_fuse_to_one_track() -> None:
    a = _fire_track("g1_a", (3.0, 4.0), 0.04, first=0.0, severity=0.05)
    b = _fire_track("g1_b", (3.2, 4.1), 0.04, first=2.0, severity=0.08)
    far = _fire_track("g1_c", (9.0, 1.0), 0.04)
    person = _fire_track("g1_c", (3.1, 4.0), 0.04, kind="person")
    fused = fuse([[a], [b], [far, person]])
    assert len(fused) == 3
    (fire,) = [tr for tr in fused if tr.kind == "fire" and tr.position[0] < 5]
    assert fire.track_id == a.track_id and fire.sources == ("g1_a", "g1_b")
    assert fire.position == pytest.approx((3.1, 4.05), abs=0.02)  # equal covariances: the mean
    assert fire.cov[0, 0] == pytest.approx(a.cov[0, 0] / 2, rel=0.1)
    assert fire.attributes["severity"] == 0.08 and fire.hits == a.hits + b.hits
    assert fuse([fused]) == fused  # already fused: nothing more to join


def test_tracks_of_one_report_never_fuse() -> None:
    a = _fire_track("g1_a", (3.0, 4.0), 0.04)
    tracker = MultiTracker("g1_a")
    for k in range(5):
        tracker.update(k * DT, [Observation("fire", (3.0, 4.0)), Observation("fire", (3.1, 4.0))])
    assert len(fuse([tracker.tracks()])) == 2 and len(fuse([[a], tracker.tracks()])) == 2


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(ValueError, match="kind"):
        Observation("flame", (0.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        Observation("fire", (float("nan"), 0.0))
    with pytest.raises(ValueError, match="std"):
        Observation("fire", (0.0, 0.0), std=0.0)
    with pytest.raises(ValueError, match="source"):
        MultiTracker("bad/id")
    tracker = MultiTracker("g1_a")
    tracker.update(1.0, [])
    with pytest.raises(ValueError, match="older"):
        tracker.update(0.5, [])
    with pytest.raises(TypeError):
        tracker.update(2.0, [("fire", (0, 0))])
    a = _fire_track("g1_a", (3.0, 4.0), 0.04)
    with pytest.raises(ValueError, match="twice"):
        fuse([[a, a]])
    with pytest.raises(ValueError, match="positive-definite"):
        Track("x", "fire", 0.0, (0, 0), (0, 0), (1.0, 2.0, 2.0, 1.0), True, 1, 0.0, 0.0, ("g1_a",))
    with pytest.raises(ValueError, match="confirm_hits"):
        TrackerConfig(confirm_hits=6)
