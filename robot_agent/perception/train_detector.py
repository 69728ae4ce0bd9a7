"""Train the fire / smoke / person segmentation net on a rendered detection data set; export ONNX.

    python -m robot_agent.perception.train_detector --data DIR [--val DIR] --out PATH.onnx \
        --epochs E --seed S

Writes PATH.onnx (what `fire_smoke.FireSmokeDetector` loads), PATH.json (the command, seed,
data set command and validation metrics) and PATH.png (the training curve). The run is
deterministic for a seed and thread count. The data set is read only through
`shared.datasets`, the contract with the simulator that renders it.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm

from robot_agent.perception.fire_smoke import CLASSES, DENSITY_LEVELS, FireSmokeDetector
from shared.datasets import Dataset, DatasetError, box_iou, unpack_masks

H, W = 120, 160
"""The robot camera's frame, pixels; the exported model takes exactly this."""


def _conv(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class SegNet(nn.Module):
    """A three-level encoder (strides 2, 4, 8; dilated at the bottom for the wide smoke
    plumes) and a skip decoder to stride 2; 1x1 head: 3 class logits + 1 density logit,
    upsampled bilinearly to the input size."""

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        w1, w2, w3 = width, 2 * width, 4 * width
        self.enc1 = nn.Sequential(_conv(3, w1, 2), _conv(w1, w1))
        self.enc2 = nn.Sequential(_conv(w1, w2, 2), _conv(w2, w2))
        self.enc3 = nn.Sequential(_conv(w2, w3, 2), _conv(w3, w3), _conv(w3, w3, dilation=2))
        self.dec2 = _conv(w3 + w2, w2)
        self.dec1 = _conv(w2 + w1, w1)
        self.head = nn.Conv2d(w1, len(CLASSES) + 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        e1 = self.enc1(x)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        d2 = self.dec2(torch.cat([F.interpolate(e3, size=e2.shape[2:], mode="bilinear", align_corners=False), e2], 1))
        d1 = self.dec1(torch.cat([F.interpolate(d2, size=e1.shape[2:], mode="bilinear", align_corners=False), e1], 1))
        return F.interpolate(self.head(d1), size=x.shape[2:], mode="bilinear", align_corners=False)


class _Probabilities(nn.Module):
    """What is exported: the net's logits through a sigmoid (class probabilities, density 0..1)."""

    def __init__(self, net: SegNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.net(x))


def targets(masks: npt.NDArray[np.uint8], labels: Sequence[dict[str, Any]]) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
    """(N, 3, H, W) class masks and (N, H, W) density targets (NaN where there is no smoke
    of known density): each smoke instance's level painted on the smoke pixels of its box."""
    cls = np.stack([m for _, m in unpack_masks(masks)], axis=1).astype(np.uint8)
    density = np.full(masks.shape, np.nan, np.float32)
    smoke = cls[:, CLASSES.index("smoke")].astype(bool)
    for n, label in enumerate(labels):
        for inst in label["instances"]:
            level = DENSITY_LEVELS.get(inst.get("smoke") or "")
            if inst["kind"] != "smoke" or level is None:
                continue
            u0, v0, u1, v1 = inst["box"]
            window = density[n, v0:v1 + 1, u0:u1 + 1]
            window[smoke[n, v0:v1 + 1, u0:u1 + 1]] = level
    return cls, density


def _load(root: Path) -> tuple[Dataset, npt.NDArray[np.uint8], npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
    data = Dataset(root, "detection")
    rgb = data.arrays["rgb"]
    if rgb.ndim != 4 or rgb.shape[1:] != (H, W, 3) or rgb.dtype != np.uint8:
        raise DatasetError(f"{root}: rgb is {rgb.dtype} {rgb.shape}, expected uint8 (N, {H}, {W}, 3)")
    cls, density = targets(data.arrays["masks"], data.labels)
    return data, rgb, cls, density


def _loss(logits: torch.Tensor, cls: torch.Tensor, density: torch.Tensor, pos_weight: torch.Tensor) -> torch.Tensor:
    """BCE (positives up-weighted per class; objects are a few % of the pixels) + soft dice per
    class, + BCE of the density logit towards its level on the smoke pixels of known density."""
    c = logits[:, :len(CLASSES)]
    bce = F.binary_cross_entropy_with_logits(c, cls, pos_weight=pos_weight[None, :, None, None])
    p = torch.sigmoid(c)
    inter = (p * cls).sum((0, 2, 3))
    dice = 1.0 - (2 * inter + 1.0) / (p.sum((0, 2, 3)) + cls.sum((0, 2, 3)) + 1.0)
    known = ~torch.isnan(density)
    dens = (F.binary_cross_entropy_with_logits(logits[:, len(CLASSES)][known], density[known])
            if known.any() else logits.sum() * 0.0)
    return bce + dice.mean() + dens


def _batch(rgb: npt.NDArray[np.uint8], cls: npt.NDArray[np.uint8], density: npt.NDArray[np.float32],
           idx: npt.NDArray[np.int64], rng: np.random.Generator | None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Tensors for samples idx; with rng, light augmentation: horizontal flip and brightness /
    contrast jitter (colour is the fire cue, so no hue change)."""
    x = rgb[idx].astype(np.float32) / 255.0
    y, d = cls[idx].astype(np.float32), density[idx]
    if rng is not None:
        flip = rng.random(len(idx)) < 0.5
        x[flip], y[flip], d[flip] = x[flip, :, ::-1], y[flip, :, :, ::-1], d[flip, :, ::-1]
        gain = rng.uniform(0.75, 1.25, (len(idx), 1, 1, 1)).astype(np.float32)
        bias = rng.uniform(-0.06, 0.06, (len(idx), 1, 1, 1)).astype(np.float32)
        x = np.clip(x * gain + bias, 0.0, 1.0)
    return (torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2))),
            torch.from_numpy(np.ascontiguousarray(y)), torch.from_numpy(np.ascontiguousarray(d)))


def export_onnx(net: SegNet, path: Path) -> None:
    """The net with its sigmoid, fixed input 1x3xHxW float32 0..1, one output (1, 4, H, W)."""
    net.eval()
    path.parent.mkdir(parents=True, exist_ok=True)
    program = torch.onnx.export(_Probabilities(net), (torch.zeros(1, 3, H, W),), input_names=["rgb"],
                                output_names=["probs"], dynamo=True, optimize=True, verbose=False)
    program.save(str(path), external_data=False)


def evaluate(detector: FireSmokeDetector, rgb: npt.NDArray[np.uint8], cls: npt.NDArray[np.uint8],
             labels: Sequence[dict[str, Any]], iou: float = 0.5) -> dict[str, Any]:
    """Per-class pixel IoU, per-instance precision / recall / F1 at box IoU >= iou (greedy
    one-to-one matching), smoke density accuracy on matched smoke, and detect() latency.

    A ground-truth instance counts if it shows at least the detector's min_area_px pixels:
    an incipient fire with no flame is not in the image, so no camera can be asked to find it.
    """
    counts = {k: {"tp": 0, "fp": 0, "fn": 0} for k in CLASSES}
    inter, union = np.zeros(len(CLASSES)), np.zeros(len(CLASSES))
    density_hits = density_total = 0
    latency = []
    for n, label in enumerate(labels):
        t0 = time.perf_counter()
        probs = detector.probabilities(rgb[n])
        found = detector.detections(probs)
        latency.append(time.perf_counter() - t0)
        for c, kind in enumerate(CLASSES):
            pred = probs[c] > detector.config.thresholds[kind]
            inter[c] += np.logical_and(pred, cls[n, c]).sum()
            union[c] += np.logical_or(pred, cls[n, c]).sum()
            truth = [i for i in label["instances"]
                     if i["kind"] == kind and i["pixels"] >= detector.config.min_area_px[kind]]
            dets = [d for d in found if d.kind == kind]
            pairs = sorted(((box_iou(tuple(t["box"]), d.box), a, b) for a, t in enumerate(truth)
                            for b, d in enumerate(dets)), reverse=True)
            used_t: set[int] = set()
            used_d: set[int] = set()
            for score, a, b in pairs:
                if score < iou or a in used_t or b in used_d:
                    continue
                used_t.add(a)
                used_d.add(b)
                if kind == "smoke" and truth[a].get("smoke") in DENSITY_LEVELS:
                    density_total += 1
                    density_hits += detector.smoke_density(dets[b], probs) == truth[a]["smoke"]
            counts[kind]["tp"] += len(used_t)
            counts[kind]["fn"] += len(truth) - len(used_t)
            counts[kind]["fp"] += len(dets) - len(used_d)
    out: dict[str, Any] = {"frames": len(labels), "iou": iou}
    for c, kind in enumerate(CLASSES):
        tp, fp, fn = counts[kind]["tp"], counts[kind]["fp"], counts[kind]["fn"]
        precision = tp / (tp + fp) if tp + fp else 1.0
        recall = tp / (tp + fn) if tp + fn else 1.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        out[kind] = {"pixel_iou": round(float(inter[c] / union[c]) if union[c] else 1.0, 4),
                     "precision": round(precision, 4), "recall": round(recall, 4), "f1": round(f1, 4),
                     **counts[kind]}
    out["smoke_density_accuracy"] = round(density_hits / density_total, 4) if density_total else None
    out["smoke_density_matched"] = density_total
    out["latency_ms_median"] = round(float(np.median(latency)) * 1000.0, 3) if latency else None
    return out


def _plot(history: list[dict[str, float]], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    epochs = [h["epoch"] for h in history]
    ax.plot(epochs, [h["train_loss"] for h in history], "o-", label="train")
    ax.plot(epochs, [h["holdout_loss"] for h in history], "s-", label="held-out")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (BCE + dice + density)")
    ax.set_title(path.stem)
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _fraction(text: str) -> float:
    value = float(text)
    if not 0.0 < value < 0.5:
        raise argparse.ArgumentTypeError(f"must lie in (0, 0.5), got {value}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m robot_agent.perception.train_detector", description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, required=True, help="detection data set directory (fleet.dataset)")
    p.add_argument("--val", type=Path, help="a separately rendered detection data set to report metrics on")
    p.add_argument("--out", type=Path, required=True, help="the ONNX file to write (PATH.onnx)")
    p.add_argument("--epochs", type=_positive_int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=_positive_int, default=16)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--width", type=_positive_int, default=16, help="channels of the first level")
    p.add_argument("--holdout", type=_fraction, default=0.1, help="fraction of --data held out")
    p.add_argument("--threads", type=_positive_int, default=1, help="torch CPU threads")
    args = p.parse_args(argv)
    if args.out.suffix != ".onnx":
        p.error(f"--out must end in .onnx, got {args.out}")
    if not args.lr > 0:
        p.error(f"--lr must be > 0, got {args.lr}")
    try:
        data, rgb, cls, density = _load(args.data)
        val = _load(args.val) if args.val else None
    except (DatasetError, OSError, KeyError) as exc:
        p.error(f"cannot read data set: {exc}")

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(args.seed)
    order = rng.permutation(len(data))
    n_hold = max(1, round(len(data) * args.holdout))
    if len(data) - n_hold < 1:
        p.error(f"{args.data} has {len(data)} samples, too few to hold {n_hold} out")
    hold, train = np.sort(order[:n_hold]), order[n_hold:]

    net = SegNet(args.width)
    frac = cls[train].mean((0, 2, 3)).astype(np.float64)
    pos_weight = torch.tensor(np.clip(np.sqrt((1 - frac) / np.maximum(frac, 1e-6)), 1.0, 20.0), dtype=torch.float32)
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr, weight_decay=1e-4)
    steps = args.epochs * -(-len(train) // args.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=args.lr, total_steps=steps, pct_start=0.1)
    history: list[dict[str, float]] = []
    started = time.time()
    for epoch in range(1, args.epochs + 1):
        net.train()
        perm = rng.permutation(train)
        bar = tqdm(range(0, len(perm), args.batch_size), desc=f"epoch {epoch}/{args.epochs}", unit="batch",
                   file=sys.stderr)
        total = 0.0
        for i, start in enumerate(bar, 1):
            x, y, d = _batch(rgb, cls, density, perm[start:start + args.batch_size], rng)
            loss = _loss(net(x), y, d, pos_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item()
            bar.set_postfix(loss=f"{total / i:.4f}")
        net.eval()
        with torch.no_grad():
            hold_loss = np.mean([_loss(net(x), y, d, pos_weight).item() for x, y, d in
                                 (_batch(rgb, cls, density, hold[s:s + 64], None) for s in range(0, len(hold), 64))])
        history.append({"epoch": epoch, "train_loss": round(total / i, 5), "holdout_loss": round(float(hold_loss), 5)})
        tqdm.write(f"epoch {epoch}: train loss {total / i:.4f}, held-out loss {hold_loss:.4f}", file=sys.stderr)

    export_onnx(net, args.out)
    detector = FireSmokeDetector(args.out)
    metrics = {"holdout": evaluate(detector, rgb[hold], cls[hold], [data.labels[i] for i in hold])}
    if val is not None:
        vdata, vrgb, vcls, _ = val
        metrics["val"] = {"data": str(args.val), "command": vdata.manifest.get("command"),
                          **evaluate(detector, vrgb, vcls, vdata.labels)}
    sidecar = {
        "command": shlex.join(["python", "-m", "robot_agent.perception.train_detector", *(argv if argv is not None else sys.argv[1:])]),
        "seed": args.seed, "epochs": args.epochs, "batch_size": args.batch_size, "lr": args.lr,
        "width": args.width, "threads": args.threads, "parameters": sum(t.numel() for t in net.parameters()),
        "data": str(args.data), "data_command": data.manifest.get("command"), "data_samples": len(data),
        "holdout_samples": int(n_hold), "train_seconds": round(time.time() - started, 1),
        "input": [1, 3, H, W], "output": ["fire", "smoke", "person", "smoke_density"],
        "history": history, "metrics": metrics,
    }
    args.out.with_suffix(".json").write_text(json.dumps(sidecar, indent=1) + "\n", encoding="utf-8")
    _plot(history, args.out.with_suffix(".png"))
    print(json.dumps(metrics, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
