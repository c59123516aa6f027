"""Deep-RL baselines on the chapter's task: Stable-Baselines3 DQN and PPO (the `sb3` extra).

Same observation (`KheperaRLEnv.vector`: 8 normalised proximities, 8 colour sectors), same three
actions, reward = minus the chapter's cost. The hyperparameters (`HYPERPARAMETERS`) are SB3's
defaults except where a budget of 5,500 steps makes a default meaningless (DQN's target network
every 10,000 steps, PPO's 2,048-step rollouts) and γ, which is the chapter's (0.85), so that
both learners discount alike. Fixed here, not tuned per arena. Torch runs on one CPU thread
(`torch.set_num_threads(1)`): the machine is shared, and one thread keeps a seed's run the
same run. A model file is SB3's own zip with our versioned header added as one member.
"""

from __future__ import annotations

import copy
import io
import json
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from controller.files import (
    ModelFileError,
    check_header,
    file_header,
    sniff_format,
    write_bytes_atomic,
    wrong_kind,
)
from controller.rl.env import KheperaRLEnv
from controller.rl.policy import Decision
from controller.rl.runner import Sensed
from protocol.errors import KheperaError

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

Algorithm = Literal["dqn", "ppo"]
ALGORITHMS: tuple[Algorithm, ...] = ("dqn", "ppo")
GAMMA = 0.85  # the chapter's discount (`RLConfig.gamma`)
HYPERPARAMETERS: dict[Algorithm, dict[str, Any]] = {
    "dqn": {"learning_rate": 5e-4, "buffer_size": 100_000, "learning_starts": 500,
            "batch_size": 64, "train_freq": 4, "target_update_interval": 500,
            "exploration_fraction": 0.2, "exploration_final_eps": 0.05, "gamma": GAMMA,
            "policy_kwargs": {"net_arch": [64, 64]}},
    "ppo": {"learning_rate": 3e-4, "n_steps": 512, "batch_size": 64, "n_epochs": 10,
            "gae_lambda": 0.95, "ent_coef": 0.01, "gamma": GAMMA,
            "policy_kwargs": {"net_arch": [64, 64]}},
}
FORMAT = "khepera-sb3-model"
VERSION = 1
HEADER = "khepera.json"  # our member of SB3's zip (SB3 reads only its own members)


class BaselineError(KheperaError, ValueError):
    """The `sb3` extra is missing, or an algorithm that is not one of `ALGORITHMS`."""


def _sb3() -> Any:
    try:
        import stable_baselines3
        import torch
    except ImportError:
        raise BaselineError("the deep-RL baselines need Stable-Baselines3: "
                            "pip install -e '.[sb3]'") from None
    torch.set_num_threads(1)
    return stable_baselines3


def _algorithm_class(algo: str) -> Any:
    if algo not in ALGORITHMS:
        raise BaselineError(f"algorithm {algo!r}: expected one of {', '.join(ALGORITHMS)}")
    return {"dqn": _sb3().DQN, "ppo": _sb3().PPO}[algo]


@dataclass
class BaselineResult:
    model: BaseAlgorithm
    algo: Algorithm
    steps: int
    seed: int
    seconds: float


def train_baseline(algo: Algorithm, env: KheperaRLEnv, steps: int, seed: int,
                   progress: Callable[[int], None] | None = None) -> BaselineResult:
    """`steps` environment steps of `algo` on `env` (closed by the caller), all from `seed`."""
    if steps < 1:
        raise BaselineError(f"training needs at least one step, got {steps}")
    cls = _algorithm_class(algo)
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger

    class Progress(BaseCallback):
        def _on_step(self) -> bool:
            if progress is not None:
                progress(self.num_timesteps)
            return True

    t0 = time.perf_counter()
    # a copy: SB3 keeps (and may extend) the policy_kwargs dict it is given
    model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0,
                **copy.deepcopy(HYPERPARAMETERS[algo]))
    # SB3's own silent logger still makes an empty /tmp/SB3-<date> folder per run
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(total_timesteps=steps, callback=Progress(), progress_bar=False)
    return BaselineResult(model, algo, steps, seed, time.perf_counter() - t0)


def save_baseline(result: BaselineResult, path: str | Path,
                  metadata: dict[str, Any] | None = None) -> None:
    """SB3's zip of the model plus our header (format, version, algorithm, `metadata`),
    written atomically."""
    buf = io.BytesIO()
    result.model.save(buf)
    header = {**file_header(FORMAT, VERSION), "algo": result.algo, "steps": result.steps,
              "seed": result.seed, "seconds": result.seconds, "hyperparameters":
              HYPERPARAMETERS[result.algo], "metadata": metadata or {}}
    with zipfile.ZipFile(buf, "a") as archive:
        archive.writestr(HEADER, json.dumps(header))
    write_bytes_atomic(path, buf.getvalue())


def _header(path: Path) -> dict[str, Any]:
    other = sniff_format(path)
    if other is not None:
        raise ModelFileError(wrong_kind(path, other, FORMAT))
    try:
        with zipfile.ZipFile(path) as archive:
            header = json.loads(archive.read(HEADER))
    except FileNotFoundError:
        raise ModelFileError(f"{path}: no such model file") from None
    except (OSError, zipfile.BadZipFile, KeyError, ValueError):
        raise ModelFileError(f"{path}: damaged or not a deep-RL baseline model "
                             "(khepera rl baseline)") from None
    check_header(header, path, FORMAT, VERSION, ModelFileError)
    if header.get("algo") not in ALGORITHMS:
        raise ModelFileError(f"{path}: algo {header.get('algo')!r}, expected one of "
                             f"{', '.join(ALGORITHMS)}")
    return dict(header)


def load_baseline(path: str | Path) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """A model written by `save_baseline` and its header (`"algo"`, `"metadata"`, ...)."""
    path = Path(path)
    header = _header(path)
    try:
        model = _algorithm_class(header["algo"]).load(path, device="cpu")
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise ModelFileError(f"{path}: damaged {header['algo']} model ({exc})") from None
    return model, header


class BaselineController:
    """A trained SB3 model as an evaluation `Controller`: its greedy (deterministic) action."""

    def __init__(self, model: BaseAlgorithm, name: str, commands: list[tuple[int, int]]) -> None:
        self.model = model
        self.name = name
        self.commands = commands

    def reset(self) -> None:
        return None

    def command(self, sensed: Sensed) -> tuple[tuple[int, int], Decision | None]:
        action, _ = self.model.predict(KheperaRLEnv.vector(sensed.obs), deterministic=True)
        return self.commands[int(np.asarray(action).item())], None
