"""Every parameter of the learned behaviour, in one validated model that the model file carries.

The chapter's values are the defaults. Where the chapter is silent these are our choices:
- η = 0.3 (learning step of the weight update);
- module C sees the 8 normalised proximity values × `ps_input_scale` (2: with σ = 0.5 a
  Gaussian then spans a quarter of the sensor range, 10 units of distance; at 1 the whole
  reachable input space holds ~20 Gaussians and the robot mostly spins), module A the 8 colour
  sectors cs × `cs_input_scale`; either may be given "both";
- greedy never reverses a turn on the next step (`commit_turns`), against left-right dithering;
- a collision is "any normalised proximity reading ≥ `collision_threshold`" after the action.
  That works on hardware as well as in simulation: with the `chapter-rl` response
  ps(d) = (50 − d)/40 and the sensors at the body centre, 0.97 means an obstacle within 11.2
  units of the centre (the body radius is 10) along one of the front sensors, which are at most
  22.5° from any frontal contact point (so contact reads ≥ 0.98);
- module C learns the collision and turn costs, module A the red reward and the turn cost
  (and `a_collision_cost` per collision, 0 by default: the chapter's split of the costs);
- act_A = `act_a_gain` · Σcs · weariness factor where Σcs ≥ 0.1;
- cs comes from the camera: 8 column sectors of the red mask, `cs_per_pixel` · red pixels,
  the scale fitted so that it matches the chapter's cs = 25/3 · Σ 1/d over 3 rays (see
  `controller.rl.sensing`).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from controller.rl.rbf import ABAFParams
from controller.rl.weariness import WearinessParams

Inputs = Literal["proximity", "colour", "both"]


class RLConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    # ABA-F (chapter) and the learning step (ours)
    sigma: float = Field(0.5, gt=0)
    theta_e: float = Field(0.02, ge=0)
    theta_a: float = Field(0.1, gt=0, lt=1)
    eta: float = Field(0.3, gt=0, le=1)
    gamma: float = Field(0.85, ge=0, lt=1)
    # weariness (chapter)
    epsilon: float = Field(0.1, gt=0, le=1)
    p1: float = 2.0
    p2: float = 3.0
    # actions (chapter): a forward step in mm (= the chapter's units), a turn in rad
    forward_mm: float = Field(5.0, gt=0)
    turn_rad: float = Field(0.5, gt=0)
    # costs (chapter)
    collision_cost: float = 1.0
    turn_cost: float = 0.1
    a_turn_cost: bool = True
    a_collision_cost: float = Field(0.0, ge=0, description="collision cost seen by module A")
    # module activations (chapter; the thresholds are ours)
    proximity_active: float = Field(0.05, ge=0, le=1, description="normalised reading")
    act_c_idle: float = Field(0.01, gt=0)
    act_a_min_sum: float = Field(0.1, ge=0)
    act_a_gain: float = Field(1.0, gt=0)
    # greedy choice (ours): never reverse a turn on the very next step; a reactive greedy policy
    # otherwise dithers left-right-left where two neighbouring states prefer opposite turns
    commit_turns: bool = True
    # inputs and sensing (ours)
    c_inputs: Inputs = "proximity"
    a_inputs: Inputs = "colour"
    cs_input_scale: float = Field(0.4, gt=0, description="cs → network input (1/cs at contact)")
    ps_input_scale: float = Field(2.0, gt=0, description="normalised proximity → network input")
    collision_threshold: float = Field(0.97, gt=0, le=1)
    red_min: int = Field(100, ge=0, le=255, description="minimum R of a red pixel")
    red_ratio: float = Field(1.6, ge=1, description="R must exceed ratio · G and ratio · B")
    cs_per_pixel: float = Field(0.176, gt=0, description="cs per weighted red pixel")
    colour_arc_deg: float = Field(160.0, gt=0, lt=180, description="the colour rays' arc")

    @model_validator(mode="after")
    def _order(self) -> RLConfig:
        if self.p2 <= self.p1:
            raise ValueError(f"weariness needs p2 > p1, got p1={self.p1}, p2={self.p2}")
        return self

    def abaf(self) -> ABAFParams:
        return ABAFParams(self.sigma, self.theta_e, self.theta_a, self.eta, self.gamma)

    def weariness(self) -> WearinessParams:
        return WearinessParams(self.epsilon, self.p1, self.p2)
