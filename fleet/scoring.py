"""Scores detector predictions against the simulator's labels (precision, recall, F1, PR curves).

Matching rules, per hazard type (the paper's table: fire, smoke, thermal anomaly, intruder):

* fire, smoke: instance level. A true instance needs `MIN_PIXELS` visible pixels; smaller
  ones are "ignore" regions, and a prediction on one counts neither way (as COCO's crowd
  boxes). So is a smoke plume's `extent` beyond its visible pixels (thin smoke, dark smoke on
  the black ceiling: in the plume, not in the picture). A prediction is a true positive when
  it overlaps a true instance of its kind with IoU >= `IOU_MATCH`, or lies mostly inside one
  (intersection over its own area >= `INSIDE_MATCH`): a flame seen as two boxes is one hazard
  found, not a false alarm. A true instance is recalled when some true-positive prediction
  matches it.
* intruder: a person the personnel database does not know. True instances are the visible
  unauthorised people at least `MIN_PERSON_HEIGHT_PX` tall and whole in the frame (smaller
  people, ~8 m away at 160 x 120, and people cut by the frame's edge are too little of a
  person to identify, and are ignore regions); a person prediction flagged
  intruder that matches a worker (or no one) is a false alarm, and an intruder never flagged
  is a miss. The curve sweeps the prediction's `intruder_score`.
* thermal anomaly: one decision per view (baseline and current pair). A warning on a view
  with a true hot spot is a true positive when its box overlaps the true box (IoU > 0).

Curves sweep the confidence threshold; `f1` is at the pipeline's own operating point (its
emitted detections and flags), not at the curve's best point.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from shared.datasets import Box, box_area, box_iou

MIN_PIXELS = 30
IOU_MATCH = 0.3
INSIDE_MATCH = 0.7
MIN_PERSON_HEIGHT_PX = 24
HAZARD_TYPES = ("fire", "smoke", "thermal", "intruder")


@dataclass
class Counts:
    """Scored decisions of one hazard type: each prediction's score and whether it was right,
    the number of true instances, and the operating point's counts."""

    scores: list[float] = field(default_factory=list)
    correct: list[bool] = field(default_factory=list)
    positives: int = 0
    tp: int = 0
    fp: int = 0
    recalled: int = 0
    latency_ms: list[float] = field(default_factory=list)
    localization_m: list[float] = field(default_factory=list)
    """Horizontal distance from each located true-positive prediction to its instance's true position."""

    def add(self, score: float, correct: bool, flagged: bool = True) -> None:
        self.scores.append(score)
        self.correct.append(correct)
        if flagged:
            self.tp += correct
            self.fp += not correct

    @property
    def precision(self) -> float:
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else 1.0

    @property
    def recall(self) -> float:
        return self.recalled / self.positives if self.positives else 1.0

    @property
    def f1(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r else 0.0

    def curve(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(thresholds, precision, recall) sweeping the score from high to low.

        Recall along the curve counts correct predictions, which equals recalled instances
        where each instance has at most one match (true for thermal and intruder; for fire
        and smoke fragments can push it above the operating recall, so it is clipped to 1).
        """
        order = np.argsort(-np.asarray(self.scores, dtype=np.float64), kind="stable")
        s = np.asarray(self.scores, dtype=np.float64)[order]
        c = np.asarray(self.correct, dtype=bool)[order]
        tp = np.cumsum(c)
        fp = np.cumsum(~c)
        precision = tp / np.maximum(tp + fp, 1)
        recall = np.minimum(tp / max(self.positives, 1), 1.0)
        return s, precision, recall

    def average_precision(self) -> float:
        """Area under the interpolated precision-recall curve (VOC/COCO all-point style)."""
        _, p, r = self.curve()
        if not len(p):
            return 0.0
        r = np.concatenate([[0.0], r])
        p = np.concatenate([[p[0]], p])
        p = np.maximum.accumulate(p[::-1])[::-1]
        return float(np.sum(np.diff(r) * p[1:]))

    def summary(self) -> dict[str, Any]:
        lat = np.asarray(self.latency_ms, dtype=np.float64)
        err = np.asarray(self.localization_m, dtype=np.float64)
        return {"precision": round(self.precision, 4), "recall": round(self.recall, 4), "f1": round(self.f1, 4),
                "ap": round(self.average_precision(), 4), "positives": self.positives, "tp": self.tp,
                "fp": self.fp, "recalled": self.recalled,
                "latency_ms_median": round(float(np.median(lat)), 2) if lat.size else None,
                "latency_ms_mean": round(float(lat.mean()), 2) if lat.size else None,
                "localization_m_median": round(float(np.median(err)), 3) if err.size else None,
                "localization_m_p90": round(float(np.percentile(err, 90)), 3) if err.size else None}


def _matches(pred: Box, truth: Box) -> bool:
    if box_iou(pred, truth) >= IOU_MATCH:
        return True
    iw = min(pred[2], truth[2]) - max(pred[0], truth[0]) + 1
    ih = min(pred[3], truth[3]) - max(pred[1], truth[1]) + 1
    return iw > 0 and ih > 0 and iw * ih / box_area(pred) >= INSIDE_MATCH


def _box(value: Any) -> Box:
    if not (isinstance(value, (list, tuple)) and len(value) == 4 and all(isinstance(v, (int, float)) for v in value)):
        raise ValueError(f"a box is [u0, v0, u1, v1], got {value!r}")
    return (int(value[0]), int(value[1]), int(value[2]), int(value[3]))


def score_detection(labels: list[dict], predictions: list[dict]) -> dict[str, Counts]:
    """Fire, smoke and intruder counts over a detection data set and its predictions."""
    if len(labels) != len(predictions):
        raise ValueError(f"{len(predictions)} predictions for {len(labels)} samples")
    out = {k: Counts() for k in ("fire", "smoke", "intruder")}
    for label, pred in zip(labels, predictions):
        dets = pred.get("detections", [])
        for kind in ("fire", "smoke"):
            _score_instances(out[kind], [i for i in label["instances"] if i["kind"] == kind],
                             [(d["confidence"], _box(d["box"]), d.get("world")) for d in dets if d["kind"] == kind])
        people = [i for i in label["instances"] if i["kind"] == "person"]
        flagged = [(float(d.get("intruder_score", 0.0)), _box(d["box"]), bool(d.get("intruder")))
                   for d in dets if d["kind"] == "person"]
        k = label["intrinsics"]
        _score_intruders(out["intruder"], people, flagged, int(k["width"]), int(k["height"]))
        for c in out.values():
            c.latency_ms.append(float(pred.get("latency_ms", 0.0)))
    return out


def _score_instances(c: Counts, truths: list[dict], preds: list[tuple[float, Box, Any]]) -> None:
    kept = [t for t in truths if t["pixels"] >= MIN_PIXELS]
    real = [_box(t["box"]) for t in kept]
    ignored = ([_box(t["box"]) for t in truths if t["pixels"] < MIN_PIXELS]
               + [_box(t["extent"]) for t in truths if "extent" in t])
    c.positives += len(real)
    found = [False] * len(real)
    for conf, box, world in preds:
        hits = [i for i, t in enumerate(real) if _matches(box, t)]
        if not hits and any(_matches(box, t) for t in ignored):
            continue
        for i in hits:
            found[i] = True
        if hits and world is not None and kept[hits[0]].get("world") is not None:
            truth = kept[max(hits, key=lambda i: box_iou(box, real[i]))]["world"]
            c.localization_m.append(float(np.hypot(world[0] - truth[0], world[1] - truth[1])))
        c.add(float(conf), bool(hits))
    c.recalled += sum(found)


def _score_intruders(c: Counts, people: list[dict], preds: list[tuple[float, Box, bool]],
                     width: int, height: int) -> None:
    def identifiable(p: dict) -> bool:
        u0, v0, u1, v1 = _box(p["box"])
        return (p["pixels"] >= MIN_PIXELS and v1 - v0 + 1 >= MIN_PERSON_HEIGHT_PX
                and u0 > 0 and v0 > 0 and u1 < width - 1 and v1 < height - 1)

    intruders = [_box(p["box"]) for p in people if identifiable(p) and not p.get("authorized", True)]
    workers = [_box(p["box"]) for p in people if identifiable(p) and p.get("authorized", True)]
    small = [_box(p["box"]) for p in people if not identifiable(p)]
    c.positives += len(intruders)
    found = [False] * len(intruders)
    for score, box, flagged in preds:
        ious = [box_iou(box, t) for t in intruders]
        best = int(np.argmax(ious)) if ious else -1
        is_intruder = best >= 0 and ious[best] >= IOU_MATCH
        if not is_intruder and not any(box_iou(box, w) >= IOU_MATCH for w in workers) \
                and any(_matches(box, s) for s in small):
            continue
        if is_intruder and flagged:
            found[best] = True
        c.add(score, is_intruder, flagged)
    c.recalled += sum(found)


def score_thermal(labels: list[dict], predictions: list[dict]) -> Counts:
    if len(labels) != len(predictions):
        raise ValueError(f"{len(predictions)} predictions for {len(labels)} samples")
    c = Counts()
    for label, pred in zip(labels, predictions):
        truth = bool(label["anomaly"])
        c.positives += truth
        box = pred.get("box")
        located = truth and (label.get("box") is None or (box is not None and box_iou(_box(box), _box(label["box"])) > 0))
        warned = bool(pred["warning"])
        c.add(float(pred["max_delta_c"]), located, warned)
        c.recalled += warned and located
        c.latency_ms.append(float(pred.get("latency_ms", 0.0)))
    return c
