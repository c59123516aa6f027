"""Two modules (C: collision avoidance, A: object approach) combined as act_C·Q_C + act_A·Q_A.

During exploration each module learns on its own cost from the same transitions; activations
are not used. In exploitation the greedy action minimises the joint cost.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from controller.features import FloatArray, Observation
from controller.rl.actions import N_ACTIONS, Action
from controller.rl.config import ColourInput, Inputs, RLConfig
from controller.rl.costs import bumped, is_turn, red_cost
from controller.rl.rbf import RBFNetwork, Update
from controller.rl.sensing import N_PROXIMITY, N_SECTORS
from controller.rl.weariness import Weariness


def n_inputs(inputs: Inputs) -> int:
    return {"proximity": N_PROXIMITY, "colour": N_SECTORS, "both": N_PROXIMITY + N_SECTORS}[inputs]


#: proximity indices of the left-right mirror image
#: (docs/protocol.md order: 0 left … 5 right, 6-7 rear)
MIRROR_PROXIMITY = np.array([5, 4, 3, 2, 1, 0, 7, 6])
#: the action of the mirror image: left ↔ right, forward stays
MIRROR_ACTION = {Action.LEFT: Action.RIGHT, Action.FORWARD: Action.FORWARD,
                 Action.RIGHT: Action.LEFT}


def mirrored(obs: Observation) -> Observation:
    """What the robot would sense in the left-right mirror image of its surroundings."""
    raw = tuple(obs.proximity[i] for i in MIRROR_PROXIMITY)
    norm = obs.proximity_norm[MIRROR_PROXIMITY]
    norm.setflags(write=False)
    # the frame and its features are not mirrored: the mirror image has neither
    return replace(obs, proximity=raw, norm=norm,
                   cs=obs.colour_sectors()[::-1].copy(), camera=None, frame=None)


def colour_input(cs: FloatArray, transform: ColourInput, scale: float, ref: float) -> FloatArray:
    """cs → module input: `scale · cs`, or `scale · ln(1 + cs / ref)` (see `RLConfig`)."""
    if transform == "linear":
        return cs * scale
    return np.log1p(cs / ref) * scale


def module_input(obs: Observation, inputs: Inputs, ps_scale: float, cs_scale: float,
                 cs_transform: ColourInput = "linear", cs_ref: float = 0.1) -> FloatArray:
    if inputs == "proximity":
        return obs.proximity_norm * ps_scale
    colour = colour_input(obs.colour_sectors(), cs_transform, cs_scale, cs_ref)
    if inputs == "colour":
        return colour
    return np.concatenate([obs.proximity_norm * ps_scale, colour])


@dataclass(frozen=True)
class Decision:
    """One greedy choice with what led to it (for the Q plots)."""

    action: int
    q_c: FloatArray
    q_a: FloatArray
    q: FloatArray
    act_c: float
    act_a: float


class ModularPolicy:
    def __init__(self, config: RLConfig | None = None) -> None:
        self.config = config or RLConfig()
        cfg = self.config
        self.net_c = RBFNetwork(n_inputs(cfg.c_inputs), N_ACTIONS, cfg.abaf())
        self.net_a = RBFNetwork(n_inputs(cfg.a_inputs), N_ACTIONS, cfg.abaf())
        self.weariness = Weariness(cfg.weariness())
        self._last_action: int | None = None

    # --- costs --------------------------------------------------------------------------
    def bumped(self, action: int, obs_next: Observation) -> bool:
        cfg = self.config
        return bumped(action, obs_next, cfg.collision_sensors, cfg.collision_threshold)

    def cost_c(self, action: int, obs_next: Observation) -> float:
        cfg = self.config
        hit = cfg.collision_cost if self.bumped(action, obs_next) else 0.0
        return hit + (cfg.turn_cost if is_turn(action) else 0.0)

    def cost_a(self, action: int, obs_next: Observation) -> float:
        """Red reward and turn cost; a collision only where A is active (see `RLConfig`)."""
        cfg = self.config
        turn = cfg.turn_cost if cfg.a_turn_cost and is_turn(action) else 0.0
        active = obs_next.sum_cs >= cfg.act_a_min_sum
        hit = cfg.a_collision_cost if active and self.bumped(action, obs_next) else 0.0
        return red_cost(obs_next.colour_sectors()) + turn + hit

    # --- learning (exploration) ---------------------------------------------------------
    def _input(self, obs: Observation, inputs: Inputs) -> FloatArray:
        cfg = self.config
        return module_input(obs, inputs, cfg.ps_input_scale, cfg.cs_input_scale,
                            cfg.cs_input, cfg.cs_log_ref)

    def x_c(self, obs: Observation) -> FloatArray:
        return self._input(obs, self.config.c_inputs)

    def x_a(self, obs: Observation) -> FloatArray:
        return self._input(obs, self.config.a_inputs)

    def _learn_one(self, obs: Observation, action: int, obs_next: Observation,
                   ) -> tuple[Update, Update]:
        uc = self.net_c.learn(self.x_c(obs), action, self.cost_c(action, obs_next),
                              self.x_c(obs_next))
        ua = self.net_a.learn(self.x_a(obs), action, self.cost_a(action, obs_next),
                              self.x_a(obs_next))
        return uc, ua

    def learn(self, obs: Observation, action: int, obs_next: Observation) -> tuple[Update, Update]:
        """Both modules learn the transition; with `mirror_transitions` A also its mirror image.

        The robot, its sensors and the costs are left-right symmetric, so the mirrored
        transition (sensors mirrored, left ↔ right) is as real as the observed one; it doubles
        A's few observations of red. C, with plenty of wall observations, learns only the
        observed one (see `RLConfig`). Returns the updates of the observed transition.
        """
        out = self._learn_one(obs, action, obs_next)
        if self.config.mirror_transitions:
            m, m_next, m_action = mirrored(obs), mirrored(obs_next), MIRROR_ACTION[Action(action)]
            self.net_a.learn(self.x_a(m), m_action, self.cost_a(m_action, m_next),
                             self.x_a(m_next))
        return out

    # --- exploitation -------------------------------------------------------------------
    def act_c(self, obs: Observation) -> float:
        active = obs.proximity_norm.max() > self.config.proximity_active
        return 1.0 if active else self.config.act_c_idle

    def act_a(self, sum_cs: float, factor: float) -> float:
        if sum_cs < self.config.act_a_min_sum:
            return 0.0
        act = self.config.act_a_gain * sum_cs
        if self.config.act_a_max is not None:
            act = min(act, self.config.act_a_max)
        return act * factor

    def reset(self) -> None:
        self.weariness.reset()
        self._last_action = None

    def decide(self, obs: Observation) -> Decision:
        """Greedy action on the joint Q; advances the weariness by one step."""
        factor = self.weariness.update(obs.sum_cs)
        act_c = self.act_c(obs)
        act_a = self.act_a(obs.sum_cs, factor)
        q_c = self.net_c.q(self.x_c(obs))
        q_a = self.net_a.q(self.x_a(obs))
        q = act_c * q_c + act_a * q_a
        action = int(np.argmin(q))
        last = self._last_action
        if (self.config.commit_turns and last is not None and is_turn(last) and is_turn(action)
                and action != last):
            action = last
        self._last_action = action
        return Decision(action, q_c, q_a, q, act_c, act_a)
