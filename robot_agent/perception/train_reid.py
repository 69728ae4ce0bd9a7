"""Train the re-identification network on a rendered "reid" data set and export it to ONNX.

    python -m robot_agent.perception.train_reid --data DIR [DIR ...] --out PATH.onnx --epochs E --seed S
    python -m robot_agent.perception.train_reid --data DIR [DIR ...] --evaluate PATH.onnx

A small CNN (stem + 3 double-conv blocks, global average pool, linear 512, BN-neck) learns
from two losses on the unit-norm embedding: a cosine-margin identity classifier (CosFace),
which pulls every view of a person towards one direction, and batch-hard triplet loss on
P identities x K views a batch, which pushes the nearest other person away. Both work in
cosine space, so the personnel database's fixed threshold (0.7) means the same thing at
training and at matching time. A fifth of the identities is held out (identity-disjoint):
rank-1 and verification TPR/FPR at cosine 0.7 are measured on people never trained on.
Training is deterministic given the seed (one CPU thread). Writes PATH.onnx, PATH.json
(command, seed, metrics) and PATH.png (training curves).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm

from robot_agent.perception.reid import (
    EMBEDDING_DIM,
    INPUT_NAME,
    ReidEncoder,
    normalise,
)
from shared.datasets import CROP_H, CROP_W, Dataset

THRESHOLD = 0.7
"""The paper's match threshold on cosine similarity."""
VAL_FRACTION = 0.2


# ---------------------------------------------------------------- the network


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
        nn.MaxPool2d(2))


POOLS = ("avg", "avgmax")


class ReidNet(nn.Module):
    """(N, 3, 128, 64) RGB in 0..1 -> (N, 512) embedding (BN-neck output, not yet unit-norm).
    `pool` "avg": global average pooling of the last feature map; "avgmax": its average and
    its maximum concatenated (a small, strong cue such as a helmet or a hi-vis vest is not
    averaged away)."""

    def __init__(self, widths: tuple[int, ...] = (24, 48, 96, 160), pool: str = "avg") -> None:
        super().__init__()
        if pool not in POOLS:
            raise ValueError(f"pool {pool!r}: expected one of {POOLS}")
        self.pool = pool
        self.register_buffer("mean", torch.tensor([0.5, 0.5, 0.5]).view(1, 3, 1, 1))
        self.register_buffer("std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1))
        stem = nn.Sequential(nn.Conv2d(3, widths[0], 3, stride=2, padding=1, bias=False),
                             nn.BatchNorm2d(widths[0]), nn.ReLU(inplace=True))
        self.features = nn.Sequential(stem, *(_block(a, b) for a, b in zip(widths, widths[1:])))
        self.fc = nn.Linear(widths[-1] * (2 if pool == "avgmax" else 1), EMBEDDING_DIM, bias=False)
        self.neck = nn.BatchNorm1d(EMBEDDING_DIM)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.features((x - self.mean) / self.std)
        pooled = x.mean(dim=(2, 3))
        if self.pool == "avgmax":
            pooled = torch.cat([pooled, x.amax(dim=(2, 3))], dim=1)
        return self.neck(self.fc(pooled))


class CosFace(nn.Module):
    """Identity classifier on cosines: logits s * (cos(w_c, f) - m [c = label])."""

    def __init__(self, classes: int, scale: float = 16.0, margin: float = 0.25) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.randn(classes, EMBEDDING_DIM) * 0.01)
        self.scale, self.margin = scale, margin

    def forward(self, unit: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
        cos = unit @ F.normalize(self.weight, dim=1).T
        cos = cos - self.margin * F.one_hot(labels, cos.shape[1])
        return F.cross_entropy(self.scale * cos, labels)


def batch_hard_triplet(unit: torch.Tensor, labels: torch.Tensor, margin: float = 0.3) -> torch.Tensor:
    """Mean over anchors of relu(farthest same-person distance - nearest other-person distance
    + margin), distances 1 - cosine."""
    dist = 1.0 - unit @ unit.T
    same = labels[:, None] == labels[None, :]
    hardest_pos = (dist * same).max(dim=1).values
    hardest_neg = (dist + 4.0 * same).min(dim=1).values
    return F.relu(hardest_pos - hardest_neg + margin).mean()


# ---------------------------------------------------------------- data


def identity_split(identities: list[str], seed: int) -> tuple[set[str], set[str]]:
    """(train, validation) identity sets, disjoint, validation a VAL_FRACTION of them."""
    names = sorted(set(identities))
    order = np.random.default_rng(seed).permutation(len(names))
    n_val = max(2, int(round(VAL_FRACTION * len(names))))
    val = {names[i] for i in order[:n_val]}
    return set(names) - val, val


def pk_batches(groups: list[npt.NDArray[np.int64]], p: int, k: int,
               rng: np.random.Generator) -> list[npt.NDArray[np.int64]]:
    """One epoch of PK batches: every identity once, P identities x K of their samples a batch
    (drawn with replacement where a person has fewer than K)."""
    order = rng.permutation(len(groups))
    batches = []
    for start in range(0, len(order) - p + 1, p):
        batches.append(np.concatenate([rng.choice(groups[g], k, replace=len(groups[g]) < k)
                                       for g in order[start:start + p]]))
    return batches


def augment(x: torch.Tensor, gen: torch.Generator, shift: int = 6) -> torch.Tensor:
    """Random horizontal flip, global brightness/contrast and a small random crop (a shift of up
    to `shift` pixels, zero-padded): the viewpoint, lighting and box jitter a robot sees. Hue is
    left alone: clothing colour is what tells people apart."""
    n = x.shape[0]
    flip = torch.rand(n, generator=gen) < 0.5
    x = torch.where(flip[:, None, None, None], x.flip(3), x)
    gain = 0.7 + 0.6 * torch.rand(n, 1, 1, 1, generator=gen)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    contrast = 0.8 + 0.4 * torch.rand(n, 1, 1, 1, generator=gen)
    x = ((x - mean) * contrast + mean) * gain
    padded = F.pad(x, (shift, shift, shift, shift))
    du = torch.randint(0, 2 * shift + 1, (n,), generator=gen)
    dv = torch.randint(0, 2 * shift + 1, (n,), generator=gen)
    x = torch.stack([padded[i, :, dv[i]:dv[i] + CROP_H, du[i]:du[i] + CROP_W] for i in range(n)])
    return x.clamp(0.0, 1.0)


def to_tensor(crops: npt.NDArray[np.uint8]) -> torch.Tensor:
    return torch.from_numpy(crops).permute(0, 3, 1, 2).float().div_(255.0)


# ---------------------------------------------------------------- metrics


def reid_metrics(emb: npt.NDArray[np.float32], identities: list[str],
                 threshold: float = THRESHOLD) -> dict[str, float]:
    """Rank-1 and verification rates of unit embeddings.

    Rank-1: each person's first sample is the gallery (one photo per person, like enrolment),
    every other sample a query; a query scores when its most similar gallery photo is its own.
    TPR / FPR: the fraction of same-person / different-person pairs of all samples whose
    cosine is >= threshold."""
    ids = np.asarray(identities)
    first: dict[str, int] = {}
    for i, name in enumerate(identities):
        first.setdefault(name, i)
    gallery = np.array(sorted(first.values()))
    queries = np.setdiff1d(np.arange(len(ids)), gallery)
    sim = emb @ emb.T
    rank1 = (float(np.mean(ids[gallery[np.argmax(sim[np.ix_(queries, gallery)], axis=1)]] == ids[queries]))
             if len(queries) else float("nan"))
    upper = np.triu(np.ones_like(sim, dtype=bool), k=1)
    same = (ids[:, None] == ids[None, :]) & upper
    diff = (ids[:, None] != ids[None, :]) & upper
    accept = sim >= threshold
    return {"rank1": rank1,
            "tpr": float(accept[same].mean()) if same.any() else float("nan"),
            "fpr": float(accept[diff].mean()) if diff.any() else float("nan"),
            "identities": len(first), "samples": len(ids)}


@torch.no_grad()
def embed_torch(model: nn.Module, crops: npt.NDArray[np.uint8], batch: int = 256) -> npt.NDArray[np.float32]:
    model.eval()
    out = [model(to_tensor(crops[i:i + batch])).numpy() for i in range(0, len(crops), batch)]
    return normalise(np.concatenate(out))


# ---------------------------------------------------------------- training


def load(dirs: list[Path]) -> tuple[npt.NDArray[np.uint8], list[str], list[Dataset]]:
    """Crops and identities of one or more reid data sets, concatenated."""
    sets = [Dataset(d, "reid") for d in dirs]
    crops = np.concatenate([ds.arrays["crops"] for ds in sets])
    return crops, [str(lab["identity"]) for ds in sets for lab in ds.labels], sets


def train(data: list[Path], out: Path, epochs: int, seed: int, p: int = 16, k: int = 4,
          lr: float = 2e-3, pool: str = "avg", margin: float = 0.25) -> dict[str, Any]:
    """Train, export PATH.onnx and write PATH.json and PATH.png; returns the sidecar."""
    started = time.time()
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True)
    rng = np.random.default_rng(seed)
    gen = torch.Generator().manual_seed(seed)

    crops, identities, sets = load(data)
    train_ids, val_ids = identity_split(identities, seed)
    val_idx = np.array([i for i, name in enumerate(identities) if name in val_ids])
    by_id: dict[str, list[int]] = defaultdict(list)
    for i, name in enumerate(identities):
        if name in train_ids:
            by_id[name].append(i)
    names = sorted(by_id)
    groups = [np.array(by_id[n]) for n in names]
    label_of = np.full(len(identities), -1)
    for c, g in enumerate(groups):
        label_of[g] = c
    if len(groups) < p:
        raise SystemExit(f"{data}: {len(groups)} training identities, need at least P={p}")

    model = ReidNet(pool=pool)
    head = CosFace(len(groups), margin=margin)
    params = list(model.parameters()) + list(head.parameters())
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=5e-4)
    steps = epochs * (len(groups) // p)
    warmup = max(1, steps // 20)
    sched = torch.optim.lr_scheduler.LambdaLR(  # linear warm-up, then cosine decay to zero
        opt, lambda s: min((s + 1) / warmup, 0.5 * (1 + np.cos(np.pi * min(s / steps, 1.0)))))
    history: list[dict[str, float]] = []
    bar = tqdm(total=steps, desc="train_reid", unit="batch", file=sys.stderr)
    for epoch in range(epochs):
        model.train()
        losses = []
        for batch in pk_batches(groups, p, k, rng):
            x = augment(to_tensor(crops[batch]), gen)
            y = torch.from_numpy(label_of[batch])
            unit = F.normalize(model(x), dim=1)
            loss_id, loss_tri = head(unit, y), batch_hard_triplet(unit, y)
            opt.zero_grad()
            (loss_id + loss_tri).backward()
            opt.step()
            sched.step()
            losses.append((loss_id.item(), loss_tri.item()))
            bar.update()
            bar.set_postfix(id=f"{loss_id.item():.3f}", tri=f"{loss_tri.item():.3f}")
        val = reid_metrics(embed_torch(model, crops[val_idx]), [identities[i] for i in val_idx])
        mean = np.mean(losses, axis=0)
        history.append({"epoch": epoch + 1, "loss_id": float(mean[0]), "loss_triplet": float(mean[1]), **val})
        bar.write(f"epoch {epoch + 1}: id {mean[0]:.3f} triplet {mean[1]:.3f} val rank-1 {val['rank1']:.3f} "
                  f"TPR {val['tpr']:.3f} FPR {val['fpr']:.4f} @ {THRESHOLD}")
    bar.close()

    out.parent.mkdir(parents=True, exist_ok=True)
    export_onnx(model, out)
    onnx_val = reid_metrics(ReidEncoder(out).embed(crops[val_idx]), [identities[i] for i in val_idx])
    sidecar = {
        "command": "python -m robot_agent.perception.train_reid " + shlex.join(sys.argv[1:]),
        "seed": seed, "epochs": epochs, "p": p, "k": k, "lr": lr, "pool": pool, "margin": margin,
        "threshold": THRESHOLD,
        "data": {"sets": [{"path": str(ds.root), "command": ds.manifest.get("command"),
                           "seeds": ds.manifest.get("seeds"), "samples": len(ds)} for ds in sets],
                 "train_identities": len(train_ids), "val_identities": len(val_ids)},
        "parameters": int(sum(t.numel() for t in model.parameters())),
        "onnx_bytes": out.stat().st_size,
        "train_seconds": round(time.time() - started, 1),
        "metrics": {"validation": onnx_val},
        "history": history,
    }
    out.with_suffix(".json").write_text(json.dumps(sidecar, indent=1) + "\n", encoding="utf-8")
    plot_history(history, out.with_suffix(".png"))
    return sidecar


def export_onnx(model: nn.Module, path: Path) -> None:
    """Export with a dynamic batch axis, as one self-contained file."""
    model.eval()
    dummy = torch.zeros(2, 3, CROP_H, CROP_W)
    torch.onnx.export(model, (dummy,), str(path), input_names=[INPUT_NAME], output_names=["embedding"],
                      dynamic_axes={INPUT_NAME: {0: "n"}, "embedding": {0: "n"}}, external_data=False)


def plot_history(history: list[dict[str, float]], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(ep, [h["loss_id"] for h in history], label="identity (CosFace)")
    a.plot(ep, [h["loss_triplet"] for h in history], label="batch-hard triplet")
    a.set_xlabel("epoch"), a.set_ylabel("training loss"), a.legend()
    for key in ("rank1", "tpr", "fpr"):
        b.plot(ep, [h[key] for h in history], label=f"val {key}" + ("" if key == "rank1" else f" @ {THRESHOLD}"))
    b.set_xlabel("epoch"), b.set_ylim(0, 1), b.legend(), b.set_title("held-out identities")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m robot_agent.perception.train_reid", description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, nargs="+", required=True,
                    help="reid data sets (python -m fleet.dataset reid ...), used together")
    ap.add_argument("--out", type=Path, help="PATH.onnx to write (with PATH.json and PATH.png)")
    ap.add_argument("--evaluate", type=Path, metavar="ONNX", help="only score these weights on --data")
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pool", choices=POOLS, default="avg", help="global pooling of the last feature map")
    ap.add_argument("--margin", type=float, default=0.25, help="CosFace cosine margin m")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    if args.evaluate is not None:
        crops, identities, _ = load(args.data)
        started = time.perf_counter()
        emb = ReidEncoder(args.evaluate).embed(crops)
        ms = (time.perf_counter() - started) * 1e3 / max(len(crops), 1)
        metrics = reid_metrics(emb, identities)
        print(json.dumps({**metrics, "ms_per_crop_batched": round(ms, 3)}, indent=1))
        return 0
    if args.out is None or args.out.suffix != ".onnx":
        ap.error("--out PATH.onnx is required to train")
    if args.epochs < 1:
        ap.error("--epochs must be >= 1")
    if not 0.0 <= args.margin < 1.0:
        ap.error("--margin must be in [0, 1)")
    sidecar = train(args.data, args.out, args.epochs, args.seed, pool=args.pool, margin=args.margin)
    print(json.dumps(sidecar["metrics"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
