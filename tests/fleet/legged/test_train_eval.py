"""Training smoke run (checkpoint, resume, export -> runtime) and a tiny evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fleet.legged.evaluate import DEFAULT_REFERENCE, EvalConfig, evaluate
from shared.g1 import G1_DEFAULT_JOINT_POS, G1_JOINT_RANGES
from shared.locomotion_policy import MlpPolicy, OBS_DIM
from tests.fleet.legged.helpers import random_policy


def test_train_resume_export_and_run(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    pytest.importorskip("rsl_rl")
    import torch

    from fleet.legged.train import TrainConfig, train
    from robot_agent.action.policy_runtime import PolicyRuntime

    torch.set_num_threads(1)
    cfg = TrainConfig(num_envs=4, iterations=2, horizon=4, log_dir=str(tmp_path), save_interval=1,
                      episode_length_s=1.0, hidden_dims=(32, 32))
    out = train(cfg, progress=False)
    assert Path(out["checkpoint"]).name == "model_2.pt" and (tmp_path / "latest.pt").exists()
    assert (tmp_path / "training.png").stat().st_size > 0
    history = json.loads((tmp_path / "history.json").read_text())
    assert [h["iteration"] for h in history] == [1, 2]
    out2 = train(TrainConfig(**{**cfg.__dict__, "resume": "latest"}), progress=False)
    assert Path(out2["checkpoint"]).name == "model_4.pt"
    assert [h["iteration"] for h in json.loads((tmp_path / "history.json").read_text())] == [1, 2, 3, 4]

    # the export runs without the training code and matches the torch actor
    policy = MlpPolicy.load(out2["policy"])
    obs = np.random.default_rng(0).normal(size=(5, OBS_DIM)).astype(np.float32)
    from fleet.legged.train import make_runner
    runner, _ = make_runner(cfg)
    runner.load(str(tmp_path / "latest.pt"))
    ref = runner.alg.get_policy().as_jit()(torch.from_numpy(obs)).detach().numpy()
    np.testing.assert_allclose(policy(obs), ref, atol=1e-4)

    rt = PolicyRuntime(out2["policy"])
    t = rt.step((0.5, 0, 0), G1_DEFAULT_JOINT_POS, np.zeros(29), (1, 0, 0, 0), np.zeros(3))
    low, high = np.array(G1_JOINT_RANGES).T
    assert t.q.shape == (29,) and np.all(np.isfinite(t.q)) and np.all((low <= t.q) & (t.q <= high))


def test_tiny_evaluation_writes_results(tmp_path: Path) -> None:
    policy = random_policy(tmp_path / "p.npz")
    cfg = EvalConfig(commands=((0.5, 0.0, 0.0),), duration=1.0, settle=0.2, push_forces=(50.0,), push_runs=1,
                     push_interval=0.5)
    res = evaluate(policy, tmp_path / "eval", cfg, reference=DEFAULT_REFERENCE)
    data = json.loads((tmp_path / "eval" / "results.json").read_text())
    assert data == json.loads(json.dumps(res))
    c = data["ours"]["commands"][0]
    assert c["command"] == [0.5, 0.0, 0.0] and np.isfinite(c["xy_rmse"]) and c["falls"] in (0, 1)
    assert data["ours"]["pushes"][0]["force_n"] == 50.0
    assert "| (0.5, 0, 0) |" in (tmp_path / "eval" / "results.md").read_text()
    assert (tmp_path / "eval" / "results.png").stat().st_size > 5_000
    if "skipped" not in data["peer"]:
        assert data["peer"]["commands"][0]["falls"] == 0  # Unitree's policy walks at 0.5 m/s
        assert data["ours_on_unitree"]["model"] == "unitree_g1/scene_12dof.xml"
        assert np.isfinite(data["ours_on_unitree"]["commands"][0]["xy_rmse"])
        assert "## ours_on_unitree" in (tmp_path / "eval" / "results.md").read_text()


def test_our_policy_walks_on_unitrees_model_through_the_contract() -> None:
    """The default policy on Unitree's own scene_12dof.xml (its joints, masses and feet): it
    walks forward without falling, which a wrong joint map or gain would not."""
    from fleet.legged.evaluate import evaluate_ours_on_unitree
    from robot_agent.action.policy_locomotion import DEFAULT_POLICY

    if not (DEFAULT_REFERENCE / "unitree_g1" / "scene_12dof.xml").exists():
        pytest.skip(f"no Unitree reference at {DEFAULT_REFERENCE}")
    cfg = EvalConfig(commands=((0.5, 0.0, 0.0),), duration=4.0, settle=1.0, push_forces=())
    (c,) = evaluate_ours_on_unitree(DEFAULT_POLICY, DEFAULT_REFERENCE, cfg)["commands"]
    assert c["falls"] == 0 and c["xy_rmse"] < 0.45, c  # measured 0.35 over 4 s; standing still gives 0.5


def test_evaluation_skips_a_missing_peer(tmp_path: Path) -> None:
    cfg = EvalConfig(commands=((0.0, 0.0, 0.0),), duration=0.1, settle=0.0, push_forces=())
    res = evaluate(random_policy(tmp_path / "p.npz"), tmp_path / "e", cfg, reference=tmp_path / "nowhere")
    assert "lacks" in res["peer"]["skipped"]


def test_a_reward_scale_flag_replaces_one_term_and_bad_ones_are_refused() -> None:
    pytest.importorskip("rsl_rl")
    import argparse

    from fleet.legged.rewards import DEFAULT_SCALES
    from fleet.legged.train import TrainConfig, reward_scale

    scales = TrainConfig(reward_scales=(reward_scale("track_ang_vel_z=1.25"),)).env_config.reward_scales
    assert scales == DEFAULT_SCALES | {"track_ang_vel_z": 1.25}
    for bad in ("track_ang_vel_z", "no_such_term=1", "track_ang_vel_z=fast", "track_ang_vel_z=inf"):
        with pytest.raises(argparse.ArgumentTypeError):
            reward_scale(bad)


def test_a_symmetric_run_trains_on_each_batch_and_its_mirror(tmp_path: Path) -> None:
    pytest.importorskip("rsl_rl")
    from fleet.legged.train import TrainConfig, make_runner, train

    cfg = TrainConfig(num_envs=4, iterations=1, horizon=4, log_dir=str(tmp_path), episode_length_s=1.0,
                      hidden_dims=(32, 32), symmetry=True)
    runner, _ = make_runner(cfg)
    assert runner.alg.symmetry is not None and runner.alg.symmetry.use_data_augmentation
    assert train(cfg, progress=False)["final"]["iteration"] == 1
