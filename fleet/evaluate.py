"""Trials that reproduce the paper's tables: `python -m fleet.evaluate detection|scenarios --seeds A-B --out DIR`.

scenarios: seeded end-to-end trials of the whole fleet, scored against the simulator's ground
truth (fleet/evaluate_scenarios.py, docs/EVALUATION.md).

detection: renders held-out data sets from the given seeds (RGB-D frames with fires, smoke,
workers and intruders; thermal views before and after valve faults; the roster's enrolment
photos), has the robot's perception score them in its own process (`--scorer`, by default
`python -m robot_agent.perception.score`: the simulator and the agent never import each
other, the data set files are their contract), then matches the predictions to the labels
(`fleet.scoring`) and writes DIR/results.json, DIR/results.md and DIR/pr_curves.png.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from fleet import evaluate_scenarios
from fleet.dataset import parse_seeds, render_detection, render_reid, render_thermal
from fleet.scoring import HAZARD_TYPES, Counts, score_detection, score_thermal
from shared.datasets import Dataset, read_jsonl

PAPER = {"fire": (0.962, 0.924, 0.942, 127), "smoke": (0.918, 0.891, 0.904, 127),
         "thermal": (0.895, 0.936, 0.915, 83), "intruder": (0.971, 0.948, 0.959, 152)}
"""The paper's Table (precision, recall, F1, latency ms on a Jetson Orin)."""
GOAL_F1 = 0.95
ENROL_SEED = 0
"""The roster's enrolment photos are taken once, like HR's, not in the trials' scenes."""
DEFAULT_SCORER = f"{shlex.quote(sys.executable)} -m robot_agent.perception.score"


def run_detection(seeds: list[int], out: Path, samples: int, thermal_samples: int, scorer: str) -> dict:
    data = out / "data"
    sets = {"detection": data / "detection", "thermal": data / "thermal", "enrol": data / "enrol"}
    if not (sets["detection"] / "manifest.json").exists():
        render_detection(seeds, samples, sets["detection"])
    if not (sets["thermal"] / "manifest.json").exists():
        render_thermal(seeds, thermal_samples, sets["thermal"])
    if not (sets["enrol"] / "manifest.json").exists():
        render_reid([ENROL_SEED], 0, sets["enrol"], roster=True)
    preds = {"detection": out / "predictions_detection.jsonl", "thermal": out / "predictions_thermal.jsonl"}
    base = shlex.split(scorer)
    for kind in ("detection", "thermal"):
        cmd = base + [kind, "--data", str(sets[kind]), "--out", str(preds[kind])]
        if kind == "detection":
            cmd += ["--enrol", str(sets["enrol"])]
        print("scoring:", shlex.join(cmd), flush=True)
        subprocess.run(cmd, check=True)
    counts = score_detection(Dataset(sets["detection"], "detection").labels, read_jsonl(preds["detection"]))
    counts["thermal"] = score_thermal(Dataset(sets["thermal"], "thermal").labels, read_jsonl(preds["thermal"]))
    results = {"seeds": seeds, "samples": {"detection": samples, "thermal": thermal_samples},
               "scorer": scorer, "goal_f1": GOAL_F1,
               "hazards": {k: counts[k].summary() for k in HAZARD_TYPES},
               "paper": {k: dict(zip(("precision", "recall", "f1", "latency_ms"), v)) for k, v in PAPER.items()}}
    rgb = counts["fire"].summary()["latency_ms_mean"] or 0.0
    thermal = counts["thermal"].summary()["latency_ms_mean"] or 0.0
    # One RGB-D frame through detection, localisation and re-id, plus one thermal frame.
    results["pipeline_ms_per_frame"] = round(rgb + thermal, 2)
    (out / "results.json").write_text(json.dumps(results, indent=1), encoding="utf-8")
    (out / "results.md").write_text(markdown(results), encoding="utf-8")
    plot_curves(counts, out / "pr_curves.png")
    return results


def markdown(results: dict) -> str:
    rows = ["| Hazard | Precision | Recall | F1 | AP | Latency (ms, median) | Paper P / R / F1 / latency |",
            "|---|---|---|---|---|---|---|"]
    for k in HAZARD_TYPES:
        h, p = results["hazards"][k], results["paper"][k]
        rows.append(f"| {k} | {h['precision']:.3f} | {h['recall']:.3f} | {h['f1']:.3f} | {h['ap']:.3f} | "
                    f"{h['latency_ms_median']} | {p['precision']:.3f} / {p['recall']:.3f} / {p['f1']:.3f} / "
                    f"{p['latency_ms']} |")
    rows.append("")
    rows.append("Localisation (horizontal error of true-positive detections, median / p90): " + ", ".join(
        f"{k} {results['hazards'][k]['localization_m_median']} / {results['hazards'][k]['localization_m_p90']} m"
        for k in ("fire", "smoke") if results["hazards"][k]["localization_m_median"] is not None) + ".")
    rows.append("")
    rows.append(f"Whole perception pipeline: {results['pipeline_ms_per_frame']} ms per RGB-D + thermal frame "
                f"(one core). Seeds {results['seeds'][0]}-{results['seeds'][-1]}; "
                f"positives per type: " + ", ".join(f"{k} {results['hazards'][k]['positives']}" for k in HAZARD_TYPES))
    return "\n".join(rows) + "\n"


def plot_curves(counts: dict[str, Counts], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for k in HAZARD_TYPES:
        _, p, r = counts[k].curve()
        c = counts[k]
        ax.plot(r, p, label=f"{k} (AP {c.average_precision():.3f}, F1 {c.f1:.3f})")
        ax.plot([c.recall], [c.precision], "o", color=ax.lines[-1].get_color())
    ax.set_xlabel("recall")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1.02)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title("Detection on held-out seeds (dots: operating point)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m fleet.evaluate", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="trial", required=True)
    d = sub.add_parser("detection", help="precision, recall, F1 and latency per hazard type")
    d.add_argument("--seeds", required=True, type=parse_seeds, help="held-out seeds, A-B or A,B,C")
    d.add_argument("--out", required=True, type=Path, help="output directory")
    d.add_argument("--samples", type=int, default=400, help="RGB-D frames to render (default 400)")
    d.add_argument("--thermal-samples", type=int, default=200, help="thermal views (default 200)")
    d.add_argument("--scorer", default=DEFAULT_SCORER, help="command that writes predictions (default: the robot's perception)")
    evaluate_scenarios.add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.trial == "scenarios":
        return evaluate_scenarios.main(args, parser)
    if args.samples < 1 or args.thermal_samples < 1:
        parser.error("--samples and --thermal-samples must be at least 1")
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        results = run_detection(args.seeds, args.out, args.samples, args.thermal_samples, args.scorer)
    except subprocess.CalledProcessError as exc:
        print(f"evaluate: the scorer failed (exit {exc.returncode}): {shlex.join(exc.cmd)}", file=sys.stderr)
        return 1
    print((args.out / "results.md").read_text(encoding="utf-8"))
    failed = [k for k in HAZARD_TYPES if results["hazards"][k]["f1"] < GOAL_F1]
    print(f"goal F1 >= {GOAL_F1}: " + ("met for every type" if not failed else "missed for " + ", ".join(failed)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
