"""Train the fire / smoke / person segmentation net on a rendered detection data set; export ONNX.

    python -m robot_agent.perception.train_detector --data DIR [DIR ...] [--val DIR] --out PATH.onnx \
        --epochs E --seed S [--init OLD.onnx --hard-negatives K] [--smoke-weight M] \
        [--small-smoke K --small-smoke-px P] [--jpeg-quality Q]

With --init the net starts from an exported model (its batch norms are folded into the convs,
so the net is built without them and fine-tuned as it is); --hard-negatives K weights by 1 + K
the BCE of every pixel that model got wrong (its false positives, e.g. smoke read on the dark
ceiling, and its misses). --small-smoke K weights by 1 + K the smoke BCE on the pixels of
every smoke instance of at most P visible pixels: the small light wisps that a loss summed
over all pixels leaves to the big plumes. --jpeg-quality Q trains (and reports) on the frames
round-tripped through JPEG at quality Q, as the robot's camera sends them (`score.JPEG_QUALITY`),
instead of on the raw renders: faint smoke is what compression blurs first.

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

import cv2
import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm

from robot_agent.perception.fire_smoke import CLASSES, DENSITY_LEVELS, FireSmokeDetector
from robot_agent.perception.score import JPEG_QUALITY, encode_rgb_jpeg
from shared.datasets import Dataset, DatasetError, box_iou, unpack_masks

H, W = 120, 160
"""The robot camera's frame, pixels; the exported model takes exactly this."""


def _conv(cin: int, cout: int, stride: int = 1, dilation: int = 1, fused: bool = False) -> nn.Sequential:
    """Conv 3x3 + batch norm + ReLU; fused: conv with a bias and no norm (an exported net's form)."""
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation, bias=fused),
                         nn.Identity() if fused else nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class SegNet(nn.Module):
    """A three-level encoder (strides 2, 4, 8; dilated at the bottom for the wide smoke
    plumes) and a skip decoder to stride 2; 1x1 head: 3 class logits + 1 density logit,
    upsampled bilinearly to the input size."""

    def __init__(self, width: int = 16, fused: bool = False) -> None:
        super().__init__()
        w1, w2, w3 = width, 2 * width, 4 * width
        c = lambda *a, **k: _conv(*a, **k, fused=fused)  # noqa: E731
        self.enc1 = nn.Sequential(c(3, w1, 2), c(w1, w1))
        self.enc2 = nn.Sequential(c(w1, w2, 2), c(w2, w2))
        self.enc3 = nn.Sequential(c(w2, w3, 2), c(w3, w3), c(w3, w3, dilation=2))
        self.dec2 = c(w3 + w2, w2)
        self.dec1 = c(w2 + w1, w1)
        self.head = nn.Conv2d(w1, len(CLASSES) + 1, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        e1 = self.enc1(x)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        d2 = self.dec2(torch.cat([F.interpolate(e3, size=e2.shape[2:], mode="bilinear", align_corners=False), e2], 1))
        d1 = self.dec1(torch.cat([F.interpolate(d2, size=e1.shape[2:], mode="bilinear", align_corners=False), e1], 1))
        return F.interpolate(self.head(d1), size=x.shape[2:], mode="bilinear", align_corners=False)


def from_onnx(path: Path) -> SegNet:
    """A fused SegNet holding the weights of an exported model (batch norms folded into the
    convs by the export, whose initializer `net.X.weight_bias` is conv `X`'s bias; a model
    exported from a fused net names it `net.X.bias`)."""
    import onnx
    from onnx import numpy_helper

    weights = {i.name: numpy_helper.to_array(i) for i in onnx.load(str(path)).graph.initializer}
    width = int(weights["net.enc1.0.0.weight"].shape[0])
    net = SegNet(width, fused=True)
    state = {}
    for key in net.state_dict():
        names = ["net." + key] + (["net." + key[:-len(".bias")] + ".weight_bias"] if key.endswith(".bias") else [])
        name = next((n for n in names if n in weights), None)
        if name is None:
            raise DatasetError(f"{path}: no initializer {names[0]}; not a model this trainer exported")
        state[key] = torch.from_numpy(np.array(weights[name], np.float32))
    net.load_state_dict(state)
    return net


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


def small_smoke_pixels(cls: npt.NDArray[np.uint8], labels: Sequence[dict[str, Any]],
                       max_px: int) -> npt.NDArray[np.uint8]:
    """(N, H, W) 1 on the smoke pixels inside the box of each smoke instance of at most max_px pixels."""
    out = np.zeros((cls.shape[0], *cls.shape[2:]), np.uint8)
    smoke = cls[:, CLASSES.index("smoke")]
    for n, label in enumerate(labels):
        for inst in label["instances"]:
            if inst["kind"] == "smoke" and inst["pixels"] <= max_px:
                u0, v0, u1, v1 = inst["box"]
                out[n, v0:v1 + 1, u0:u1 + 1] |= smoke[n, v0:v1 + 1, u0:u1 + 1]
    return out


def _load(root: Path) -> tuple[Dataset, npt.NDArray[np.uint8], npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
    data = Dataset(root, "detection")
    rgb = data.arrays["rgb"]
    if rgb.ndim != 4 or rgb.shape[1:] != (H, W, 3) or rgb.dtype != np.uint8:
        raise DatasetError(f"{root}: rgb is {rgb.dtype} {rgb.shape}, expected uint8 (N, {H}, {W}, 3)")
    cls, density = targets(data.arrays["masks"], data.labels)
    return data, rgb, cls, density


def _loss(logits: torch.Tensor, cls: torch.Tensor, density: torch.Tensor, pos_weight: torch.Tensor,
          weight: torch.Tensor | None = None) -> torch.Tensor:
    """BCE (positives up-weighted per class; objects are a few % of the pixels; optional
    per-pixel weights, e.g. hard negatives) + soft dice per class, + BCE of the density logit
    towards its level on the smoke pixels of known density."""
    c = logits[:, :len(CLASSES)]
    bce = F.binary_cross_entropy_with_logits(c, cls, weight=weight, pos_weight=pos_weight[None, :, None, None])
    p = torch.sigmoid(c)
    inter = (p * cls).sum((0, 2, 3))
    dice = 1.0 - (2 * inter + 1.0) / (p.sum((0, 2, 3)) + cls.sum((0, 2, 3)) + 1.0)
    known = ~torch.isnan(density)
    dens = (F.binary_cross_entropy_with_logits(logits[:, len(CLASSES)][known], density[known])
            if known.any() else logits.sum() * 0.0)
    return bce + dice.mean() + dens


def _batch(rgb: npt.NDArray[np.uint8], cls: npt.NDArray[np.uint8], density: npt.NDArray[np.float32],
           idx: npt.NDArray[np.int64], rng: np.random.Generator | None,
           hard: npt.NDArray[np.uint8] | None = None, hard_weight: float = 0.0,
           small: npt.NDArray[np.uint8] | None = None, small_weight: float = 0.0,
           ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Tensors for samples idx and per-pixel BCE weights (1 + hard_weight * hard, the smoke
    channel's also times 1 + small_weight * small; None without either); with rng, light
    augmentation: horizontal flip and brightness / contrast jitter (colour is the fire cue,
    so no hue change)."""
    x = rgb[idx].astype(np.float32) / 255.0
    y, d = cls[idx].astype(np.float32), density[idx]
    w = None
    if hard is not None or small is not None:
        w = np.ones(y.shape, np.float32) if hard is None else 1.0 + np.float32(hard_weight) * hard[idx].astype(np.float32)
        if small is not None:
            w[:, CLASSES.index("smoke")] *= 1.0 + np.float32(small_weight) * small[idx].astype(np.float32)
    if rng is not None:
        flip = rng.random(len(idx)) < 0.5
        x[flip], y[flip], d[flip] = x[flip, :, ::-1], y[flip, :, :, ::-1], d[flip, :, ::-1]
        if w is not None:
            w[flip] = w[flip, :, :, ::-1]
        gain = rng.uniform(0.75, 1.25, (len(idx), 1, 1, 1)).astype(np.float32)
        bias = rng.uniform(-0.06, 0.06, (len(idx), 1, 1, 1)).astype(np.float32)
        x = np.clip(x * gain + bias, 0.0, 1.0)
    return (torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2))),
            torch.from_numpy(np.ascontiguousarray(y)), torch.from_numpy(np.ascontiguousarray(d)),
            None if w is None else torch.from_numpy(np.ascontiguousarray(w)))


def jpeg_roundtrip(rgb: npt.NDArray[np.uint8], quality: int) -> npt.NDArray[np.uint8]:
    """(N, H, W, 3) RGB frames as they come out of a JPEG encode and decode at `quality`."""
    out = np.empty_like(rgb)
    for n, frame in enumerate(rgb):
        jpeg = np.frombuffer(encode_rgb_jpeg(frame, quality), np.uint8)
        out[n] = cv2.cvtColor(cv2.imdecode(jpeg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    return out


def hard_pixels(model: Path, rgb: npt.NDArray[np.uint8], cls: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
    """(N, 3, H, W) 1 where `model` (an exported detector) is wrong at its default thresholds:
    a class pixel it misses or a background pixel it calls that class."""
    detector = FireSmokeDetector(model)
    out = np.zeros(cls.shape, np.uint8)
    thresholds = np.array([detector.config.thresholds[k] for k in CLASSES], np.float32)[:, None, None]
    for n in range(len(rgb)):
        out[n] = (detector.probabilities(rgb[n])[:len(CLASSES)] > thresholds) != cls[n].astype(bool)
    return out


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


def _quality(text: str) -> int:
    value = int(text)
    if not 1 <= value <= 100:
        raise argparse.ArgumentTypeError(f"must lie in 1..100, got {value}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m robot_agent.perception.train_detector", description=__doc__.split("\n")[0])
    p.add_argument("--data", type=Path, nargs="+", required=True,
                   help="detection data set directories (fleet.dataset), trained on together")
    p.add_argument("--val", type=Path, help="a separately rendered detection data set to report metrics on")
    p.add_argument("--out", type=Path, required=True, help="the ONNX file to write (PATH.onnx)")
    p.add_argument("--epochs", type=_positive_int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch-size", type=_positive_int, default=16)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--width", type=_positive_int, default=16, help="channels of the first level")
    p.add_argument("--holdout", type=_fraction, default=0.1, help="fraction of --data held out")
    p.add_argument("--threads", type=_positive_int, default=1, help="torch CPU threads")
    p.add_argument("--init", type=Path, help="start from this exported model (fine-tune) instead of at random")
    p.add_argument("--hard-negatives", type=float, default=0.0, metavar="K",
                   help="weight 1 + K on the pixels the --init model gets wrong (needs --init)")
    p.add_argument("--smoke-weight", type=float, default=1.0, metavar="M",
                   help="multiply the smoke positives' BCE weight by M (1: the class-frequency weight alone)")
    p.add_argument("--small-smoke", type=float, default=0.0, metavar="K",
                   help="weight 1 + K on the smoke BCE of the pixels of small smoke instances (--small-smoke-px)")
    p.add_argument("--small-smoke-px", type=_positive_int, default=300, metavar="P",
                   help="a smoke instance of at most P visible pixels is small (for --small-smoke)")
    p.add_argument("--jpeg-quality", type=_quality, default=None, metavar="Q",
                   help=f"train on the frames round-tripped through JPEG at quality Q (the camera's: {JPEG_QUALITY})")
    args = p.parse_args(argv)
    if args.out.suffix != ".onnx":
        p.error(f"--out must end in .onnx, got {args.out}")
    if not args.lr > 0:
        p.error(f"--lr must be > 0, got {args.lr}")
    if args.hard_negatives < 0 or (args.hard_negatives and args.init is None):
        p.error("--hard-negatives must be >= 0 and needs --init")
    if not args.smoke_weight > 0:
        p.error(f"--smoke-weight must be > 0, got {args.smoke_weight}")
    if args.small_smoke < 0:
        p.error(f"--small-smoke must be >= 0, got {args.small_smoke}")
    try:
        loaded = [_load(root) for root in args.data]
        val = _load(args.val) if args.val else None
        init = from_onnx(args.init) if args.init else None
    except (DatasetError, OSError, KeyError, ValueError) as exc:
        p.error(f"cannot read data set or --init model: {exc}")
    data = loaded[0][0]
    labels = [label for d, *_ in loaded for label in d.labels]
    rgb = np.concatenate([x[1] for x in loaded]) if len(loaded) > 1 else loaded[0][1]
    cls = np.concatenate([x[2] for x in loaded]) if len(loaded) > 1 else loaded[0][2]
    density = np.concatenate([x[3] for x in loaded]) if len(loaded) > 1 else loaded[0][3]
    del loaded
    if args.jpeg_quality is not None:
        rgb = jpeg_roundtrip(rgb, args.jpeg_quality)
        if val is not None:
            val = (val[0], jpeg_roundtrip(val[1], args.jpeg_quality), *val[2:])
    hard = hard_pixels(args.init, rgb, cls) if args.hard_negatives else None
    small = small_smoke_pixels(cls, labels, args.small_smoke_px) if args.small_smoke else None

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(args.seed)
    order = rng.permutation(len(rgb))
    n_hold = max(1, round(len(rgb) * args.holdout))
    if len(rgb) - n_hold < 1:
        p.error(f"{args.data} has {len(data)} samples, too few to hold {n_hold} out")
    hold, train = np.sort(order[:n_hold]), order[n_hold:]

    net = init if init is not None else SegNet(args.width)
    frac = cls[train].mean((0, 2, 3)).astype(np.float64)
    pos_weight = np.clip(np.sqrt((1 - frac) / np.maximum(frac, 1e-6)), 1.0, 20.0)
    pos_weight[CLASSES.index("smoke")] *= args.smoke_weight
    pos_weight = torch.tensor(pos_weight, dtype=torch.float32)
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
            x, y, d, w = _batch(rgb, cls, density, perm[start:start + args.batch_size], rng, hard, args.hard_negatives,
                                small, args.small_smoke)
            loss = _loss(net(x), y, d, pos_weight, w)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item()
            bar.set_postfix(loss=f"{total / i:.4f}")
        net.eval()
        with torch.no_grad():
            hold_loss = np.mean([_loss(net(x), y, d, pos_weight).item() for x, y, d, _ in
                                 (_batch(rgb, cls, density, hold[s:s + 64], None) for s in range(0, len(hold), 64))])
        history.append({"epoch": epoch, "train_loss": round(total / i, 5), "holdout_loss": round(float(hold_loss), 5)})
        tqdm.write(f"epoch {epoch}: train loss {total / i:.4f}, held-out loss {hold_loss:.4f}", file=sys.stderr)

    export_onnx(net, args.out)
    detector = FireSmokeDetector(args.out)
    metrics = {"holdout": evaluate(detector, rgb[hold], cls[hold], [labels[i] for i in hold])}
    if val is not None:
        vdata, vrgb, vcls, _ = val
        metrics["val"] = {"data": str(args.val), "command": vdata.manifest.get("command"),
                          **evaluate(detector, vrgb, vcls, vdata.labels)}
    sidecar = {
        "command": shlex.join(["python", "-m", "robot_agent.perception.train_detector", *(argv if argv is not None else sys.argv[1:])]),
        "seed": args.seed, "epochs": args.epochs, "batch_size": args.batch_size, "lr": args.lr,
        "width": net.head.in_channels, "threads": args.threads, "parameters": sum(t.numel() for t in net.parameters()),
        "init": str(args.init) if args.init else None, "hard_negatives": args.hard_negatives,
        "smoke_weight": args.smoke_weight, "small_smoke": args.small_smoke,
        "small_smoke_px": args.small_smoke_px, "jpeg_quality": args.jpeg_quality, "pos_weight": [round(float(v), 4) for v in pos_weight],
        "data": [str(d) for d in args.data],
        "data_command": [Dataset(d, "detection").manifest.get("command") for d in args.data],
        "data_samples": len(rgb),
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
