"""Learned reactive behaviour (the chapter's part 2): modular RBF Q-learning with ABA-F.

Modules: `rbf` (normalised RBF network, on-line allocation), `weariness`, `policy` (modules C
and A, joint Q, greedy = argmin cost), `sensing` (proximity and camera colour sectors), `train`,
`evaluate`, `model_file` (versioned, atomic), `env` (Gymnasium), `behaviour` (for the control
loop), `figures`. Every parameter is in `config.RLConfig`.
"""

from controller.rl.config import RLConfig
from controller.rl.model_file import ModelFileError, load_model, save_model
from controller.rl.policy import Decision, ModularPolicy
from controller.rl.rbf import ABAFParams, RBFNetwork
from controller.rl.weariness import Weariness, WearinessParams

__all__ = ["ABAFParams", "Decision", "ModelFileError", "ModularPolicy", "RBFNetwork", "RLConfig",
           "Weariness", "WearinessParams", "load_model", "save_model"]
