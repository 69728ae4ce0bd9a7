"""Export the trained actor to a small file that runs without the training code.

`.npz` (default): the MLP's weights and the observation normalizer, in the format of
`shared.locomotion_policy.MlpPolicy` (numpy only). `.pt`: TorchScript (rsl_rl's `as_jit`).

    python -m fleet.legged.export CHECKPOINT.pt OUT.npz
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from shared.locomotion_policy import MlpPolicy, OBS_DIM


def actor_to_numpy(actor) -> MlpPolicy:  # noqa: ANN001 - an rsl_rl MLPModel
    """Numpy copy of an rsl_rl MLPModel actor (ELU MLP, Gaussian mean output)."""
    import torch

    linears = [m for m in actor.mlp if isinstance(m, torch.nn.Linear)]
    weights = [m.weight.detach().cpu().numpy().astype(np.float32) for m in linears]
    biases = [m.bias.detach().cpu().numpy().astype(np.float32) for m in linears]
    norm = actor.obs_normalizer
    if isinstance(norm, torch.nn.Identity):
        mean, std, eps = np.zeros(OBS_DIM, np.float32), np.ones(OBS_DIM, np.float32), 0.0
    else:
        mean = norm._mean.detach().cpu().numpy().reshape(-1).astype(np.float32)
        std = norm._std.detach().cpu().numpy().reshape(-1).astype(np.float32)
        eps = float(norm.eps)
    return MlpPolicy(weights, biases, mean, std, eps)


def export_actor(actor, path: str | Path) -> Path:  # noqa: ANN001
    """Write the actor to `path` (.npz numpy weights, or .pt TorchScript)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".pt":
        import torch

        actor.as_jit().to("cpu").eval()
        torch.jit.script(actor.as_jit().to("cpu")).save(str(path))
    else:
        actor_to_numpy(actor).save(path)
        if path.suffix != ".npz":  # numpy appends .npz
            path = path.with_name(path.name + ".npz")
    return path


def export_checkpoint(checkpoint: str | Path, out: str | Path) -> Path:
    """Rebuild the actor from a training checkpoint and export it."""
    from fleet.legged.train import TrainConfig, make_runner

    runner, _ = make_runner(TrainConfig(num_envs=1, horizon=2, log_dir=str(Path(out).parent / ".export_tmp")))
    runner.load(str(checkpoint), map_location="cpu")
    return export_actor(runner.alg.get_policy(), out)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument("out")
    a = p.parse_args(argv)
    print(export_checkpoint(a.checkpoint, a.out))


if __name__ == "__main__":
    main()
