"""Deep-RL baselines (issue 18): SB3 DQN / PPO trained on the registered env, saved, loaded and
evaluated by `khepera rl evaluate`'s metrics from the same start poses."""

from __future__ import annotations

import asyncio
import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from controller.cli import app
from controller.experiments.rl import sim_session
from controller.experiments.rl_baselines import baseline_train, evaluate_controller
from controller.experiments.rl_gym import ArenaEnv
from controller.files import ModelFileError
from controller.rl.baselines import BaselineError, load_baseline, train_baseline
from controller.rl.config import RLConfig
from controller.rl.evaluate import RandomController, commands_for, compare
from controller.rl.model_file import save_model
from controller.rl.policy import ModularPolicy
from sim_backend.arena import load_arena


def weights(model: object) -> list[np.ndarray]:
    return [p.detach().numpy().copy() for p in model.policy.parameters()]  # type: ignore[attr-defined]


@pytest.mark.slow
def test_training_is_seeded() -> None:
    def run(seed: int) -> list[np.ndarray]:
        env = ArenaEnv(arena="e1", max_steps=100)
        try:
            return weights(train_baseline("dqn", env, 700, seed).model)
        finally:
            env.close()

    a, b, c = run(0), run(0), run(1)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))
    assert torch.get_num_threads() == 1


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_a_saved_model_loads_and_acts_alike(tmp_path: Path, algo: str,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    logs = tmp_path / "sb3-logs"  # where SB3's default logger would make its folder
    monkeypatch.setenv("SB3_LOGDIR", str(logs))
    path = tmp_path / f"{algo}.zip"
    meta = baseline_train(path, algo, "e1", 520, seed=3, max_steps=100)
    assert not logs.exists()
    model, header = load_baseline(path)
    assert header["algo"] == algo and header["metadata"]["arena"] == "e1"
    assert meta["seconds"] > 0 and header["steps"] == 520
    assert type(model).__name__ == algo.upper()
    env = ArenaEnv(arena="e1")
    try:
        obs = np.stack([env.observation_space.sample() for _ in range(50)])
    finally:
        env.close()
    again, _ = load_baseline(path)
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = again.predict(obs, deterministic=True)
    assert np.array_equal(a1, a2) and set(a1.tolist()) <= {0, 1, 2}


def test_an_rl_model_is_not_a_baseline(tmp_path: Path) -> None:
    npz = tmp_path / "e2.npz"
    save_model(ModularPolicy(), npz)
    with pytest.raises(ModelFileError, match=re.escape("e2.npz is an RL model")):
        load_baseline(npz)
    junk = tmp_path / "junk.zip"
    junk.write_bytes(b"PK\x03\x04 no")
    with pytest.raises(ModelFileError, match=re.escape("junk.zip")):
        load_baseline(junk)
    with pytest.raises(BaselineError, match="a2c"):
        train_baseline("a2c", None, 10, 0)  # type: ignore[arg-type]


def test_evaluation_uses_rl_evaluates_start_poses_and_metrics() -> None:
    """The random policy scored by `evaluate_controller` equals `compare`'s (`rl evaluate`)."""
    config = RLConfig()
    ours = evaluate_controller(
        lambda robot, seed: RandomController(commands_for(robot, config),
                                             np.random.default_rng(seed)),
        "e1", [0, 1], 40, config)
    arena = load_arena("e1")
    from controller.behaviours import Braitenberg

    theirs = asyncio.run(compare(ModularPolicy(config), lambda s: sim_session(arena, s), [0, 1],
                                 40, lambda r: Braitenberg(r.model)))
    assert ours["summary"] == theirs.report["policies"]["random"]  # type: ignore[index]
    assert ours["seeds"] == [0, 1] and len(ours["runs"]) == 2


@pytest.mark.slow
def test_cli_baseline_then_evaluate(tmp_path: Path) -> None:
    runner = CliRunner()
    model = tmp_path / "dqn.zip"
    res = runner.invoke(app, ["rl", "baseline", "--algo", "dqn", "--arena", "e1", "--steps",
                              "300", "--seed", "1", "--out", str(model)])
    assert res.exit_code == 0, res.output
    assert model.exists()
    res = runner.invoke(app, ["rl", "evaluate", "--policy", f"sb3:{model}", "--sim", "e1",
                              "--steps", "30", "--seeds", "2", "--json"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.output[res.output.index("{"):])
    summary = report["policies"]["sb3-dqn"]
    assert summary["runs"] == 2 and report["trained"]["arena"] == "e1"
    c = summary["collisions_per_1000"]
    assert c["ci95"][0] <= c["mean"] <= c["ci95"][1]


@pytest.mark.parametrize(("args", "named"), [
    (["rl", "evaluate", "--sim", "e1"], "--model"),
    (["rl", "evaluate", "--model", "m.npz", "--policy", "sb3:m.zip", "--sim", "e1"], "--policy"),
    (["rl", "evaluate", "--policy", "torch:m.pt", "--sim", "e1"], "sb3:PATH"),
    (["rl", "evaluate", "--policy", "sb3:m.zip", "--port", "/dev/null"], "--sim"),
    (["rl", "baseline", "--algo", "a2c", "--out", "m.zip", "--steps", "5"], "a2c"),
])
def test_cli_errors_name_the_option(tmp_path: Path, args: list[str], named: str) -> None:
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, res.output
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and named in lines[0]
