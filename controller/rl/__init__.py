"""Learned reactive behaviour (the chapter's part 2): modular RBF Q-learning with ABA-F.

Modules: `rbf` (normalised RBF network, on-line allocation), `weariness`, `policy` (modules C
and A, joint Q, greedy = argmin cost), `sensing` (proximity and camera colour sectors), `train`,
`evaluate`, `model_file` (versioned, atomic), `env` (Gymnasium), `registration` (its ids,
registered on import: `gymnasium.make("controller.rl:khepera/E2-v0")`), `render` (its top view),
`baselines` (Stable-Baselines3 DQN / PPO on the same task), `behaviour` (for the control loop),
`figures`. Every parameter is in `config.RLConfig`.
"""

from controller.rl.config import RLConfig
from controller.rl.model_file import ModelFileError, load_model, save_model
from controller.rl.policy import Decision, ModularPolicy
from controller.rl.rbf import ABAFParams, RBFNetwork
from controller.rl.registration import EnvOptionError, register_envs
from controller.rl.weariness import Weariness, WearinessParams

register_envs()

__all__ = ["ABAFParams", "Decision", "EnvOptionError", "ModelFileError", "ModularPolicy",
           "RBFNetwork", "RLConfig", "Weariness", "WearinessParams", "load_model", "save_model"]
