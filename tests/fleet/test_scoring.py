"""fleet.scoring: the matching rules behind the detection table, on hand-made labels."""

from __future__ import annotations

import pytest

from fleet.scoring import score_detection, score_thermal


def frame(instances: list[dict]) -> dict:
    return {"instances": instances, "intrinsics": {"fx": 100.0, "fy": 100.0, "cx": 80.0, "cy": 60.0,
                                                   "width": 160, "height": 120}}


def inst(kind: str, box, pixels: int = 500, **attrs) -> dict:
    return {"kind": kind, "id": f"{kind}_x", "box": list(box), "pixels": pixels, **attrs}


def det(kind: str, box, confidence: float = 0.9, **extra) -> dict:
    return {"kind": kind, "box": list(box), "confidence": confidence, **extra}


def test_fire_hits_misses_fragments_and_ignored_small_fires() -> None:
    labels = [
        frame([inst("fire", (10, 10, 49, 49), world=[5.0, 2.0, 0.5])]),  # found, as two fragments
        frame([inst("fire", (100, 50, 139, 99))]),                # missed
        frame([]),                                                # a false alarm
        frame([inst("fire", (0, 0, 3, 3), pixels=10)]),           # too small: ignored
    ]
    preds = [
        {"detections": [det("fire", (10, 10, 30, 49), world=[5.3, 2.4, 0.6]), det("fire", (31, 10, 49, 49), 0.8)],
         "latency_ms": 4.0},
        {"detections": [det("smoke", (100, 50, 139, 99))], "latency_ms": 4.0},
        {"detections": [det("fire", (60, 60, 70, 70), 0.4)], "latency_ms": 6.0},
        {"detections": [det("fire", (0, 0, 3, 3), 0.7)], "latency_ms": 4.0},
    ]
    c = score_detection(labels, preds)
    fire = c["fire"]
    assert (fire.positives, fire.recalled, fire.tp, fire.fp) == (2, 1, 2, 1)
    assert fire.recall == pytest.approx(0.5)
    assert fire.precision == pytest.approx(2 / 3)
    assert c["smoke"].fp == 1 and c["smoke"].positives == 0
    thresholds, precision, recall = fire.curve()
    assert list(thresholds) == [0.9, 0.8, 0.4]
    assert precision[-1] == pytest.approx(2 / 3) and recall[1] == pytest.approx(1.0)
    assert fire.summary()["latency_ms_median"] == 4.0
    assert fire.localization_m == pytest.approx([0.5])  # the fragment with a position, 0.3 by 0.4 m off


def test_smoke_outside_its_visible_pixels_but_in_its_plume_is_neither_right_nor_wrong() -> None:
    plume = inst("smoke", (40, 10, 59, 19), pixels=200, extent=[0, 0, 159, 29])
    labels = [frame([plume]), frame([plume]), frame([plume])]
    preds = [{"detections": [det("smoke", (100, 0, 150, 20))]},    # in the plume's faint part
             {"detections": [det("smoke", (40, 10, 60, 20))]},     # on the visible smoke
             {"detections": [det("smoke", (60, 60, 100, 100))]}]   # below the plume: a false alarm
    smoke = score_detection(labels, preds)["smoke"]
    assert (smoke.positives, smoke.recalled, smoke.tp, smoke.fp) == (3, 1, 1, 1)


def test_intruders_are_scored_against_authorisation_not_against_person_boxes() -> None:
    labels = [frame([inst("person", (10, 10, 40, 100), authorized=False),
                     inst("person", (80, 10, 110, 100), authorized=True),
                     inst("person", (0, 10, 20, 100), authorized=False)])]  # cut by the edge: ignored
    flagged_worker = [{"detections": [det("person", (10, 10, 40, 100), intruder=True, intruder_score=0.8),
                                      det("person", (80, 10, 110, 100), intruder=True, intruder_score=0.6)]}]
    c = score_detection(labels, flagged_worker)["intruder"]
    assert (c.positives, c.recalled, c.tp, c.fp) == (1, 1, 1, 1)
    right = [{"detections": [det("person", (12, 12, 40, 98), intruder=True, intruder_score=0.8),
                             det("person", (80, 10, 110, 100), intruder=False, intruder_score=0.1)]}]
    c = score_detection(labels, right)["intruder"]
    assert c.f1 == 1.0
    # The unflagged worker stays on the curve: a lower threshold would have flagged it.
    assert len(c.scores) == 2
    edge = [{"detections": [det("person", (0, 10, 20, 100), intruder=True, intruder_score=0.9)]}]
    c = score_detection(labels, edge)["intruder"]
    assert (c.positives, c.tp, c.fp) == (1, 0, 0)


def test_thermal_needs_the_warning_on_the_hot_spot() -> None:
    labels = [{"anomaly": True, "box": [50, 50, 60, 60]}, {"anomaly": True, "box": [50, 50, 60, 60]},
              {"anomaly": False, "box": None}, {"anomaly": False, "box": None}]
    preds = [{"max_delta_c": 40.0, "warning": True, "box": [52, 48, 70, 58]},
             {"max_delta_c": 30.0, "warning": True, "box": [0, 0, 5, 5]},       # warned, wrong place
             {"max_delta_c": 3.0, "warning": False, "box": None},
             {"max_delta_c": 20.0, "warning": True, "box": [1, 1, 9, 9]}]
    c = score_thermal(labels, preds)
    assert (c.positives, c.recalled, c.tp, c.fp) == (2, 1, 1, 2)


def test_mismatched_lengths_and_bad_boxes_are_refused() -> None:
    with pytest.raises(ValueError, match="predictions for"):
        score_detection([frame([])], [])
    with pytest.raises(ValueError, match="box"):
        score_detection([frame([])], [{"detections": [det("fire", (1, 2, 3))]}])
