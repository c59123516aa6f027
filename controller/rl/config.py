"""Every parameter of the learned behaviour, in one validated model that the model file carries.

The chapter's values are the defaults. Where the chapter is silent these are our choices
(`bench/RESULTS.md`, "Choices", shows what each one does to the E1/E2 numbers):
- η = 0.3 (learning step of the weight update);
- module C sees the 8 normalised proximity values × `ps_input_scale` (2: with σ = 0.5 a
  Gaussian then spans a quarter of the sensor range, 10 units of distance; at 1 the whole
  reachable input space holds 12–16 Gaussians and, with plain greedy, the robot of some
  training seeds turns on the spot: `bench/RESULTS.md`, issue 14), module A the 8 colour
  sectors as `cs_input_scale` · ln(1 + cs / `cs_log_ref`) (`cs_input` = "log", scale 1, ref 0.1).
  cs ∝ 1/distance, so red 50–140 units away gives cs ≤ 0.3 per sector: with the linear input
  (scale · cs) every such view lies within the θ_a reach (1.07 input units) of the Gaussian at
  "no red", ABA-F never allocates there and A cannot learn to turn towards far red (E1, where
  the one red object is mostly seen from afar, was 1.7× Braitenberg). The log input spreads
  equal distance ratios evenly; either module may be given "both";
- module A also learns the left-right mirror image of every exploration step
  (`mirror_transitions`; sensors mirrored, left ↔ right): the robot, its sensors and the costs
  are symmetric, so the mirrored step is as real as the observed one, and it doubles A's few
  observations of red (E1 seed 0 sees red in 628 of the 5,500 random steps, close in 5).
  Module C (thousands of wall observations) learns only the observed step: mirroring it too
  made the E2 robot spin in place next to an object;
- greedy never reverses a turn on the next step (`commit_turns`), against left-right dithering;
- a collision, for learning, is a forward step that ends with a normalised proximity ≥
  `collision_threshold` on one of `collision_sensors` (the ones facing forward or sideways;
  `controller.rl.costs.bumped`). 0.8 is a margin: with the `chapter-rl` response
  ps(d) = (50 − d)/40 it means an obstacle within 18 units of the centre, 8 units from the body,
  so module C learns to stop one step short of touching. Turning in place is never a collision;
- module C learns the collision and turn costs; module A the red reward, the turn cost and
  `a_collision_cost` per collision, charged only where A is active (Σcs ≥ `act_a_min_sum` after
  the step): A alone pulls the robot towards red, so A must learn that driving into the red
  object costs, while bumps into walls it cannot see (cs ≈ 0) would only blur its Q;
- act_A = min(`act_a_gain` · Σcs, `act_a_max`) · weariness factor where Σcs ≥ 0.1
  ("proportional to Σcs", up to a ceiling), gain 0.2, ceiling 0.15. In open space act_C is
  0.01 and Q_C prefers forward by the turn cost (0.1), so act_A · ΔQ_A must exceed 0.001: at
  gain 0.05 red seen at Σcs ≈ 0.15 (80 units away) gave act_A ≈ 0.007 and C's forward won even
  where Q_A preferred the turn towards red by 0.13. Next to a red object Q_A's spread grows
  with cs (≈ 3–8 at contact against Q_C's ≈ 0.9 between forward and a turn), so without the
  ceiling A drives into the object (gain 0.2 uncapped: 4 world contacts / 1000 steps in E2);
  the ceiling (reached at Σcs = 0.75) keeps act_A · ΔQ_A near C's within the collision margin;
- evaluation counts a contact the robot can sense (`contact_threshold`, 0.97: an obstacle within
  11.2 units of the centre, the body radius being 10) and, in simulation, the world's contacts;
- cs comes from the camera (`cs_source` "camera"): 8 column sectors of the red mask,
  `cs_per_pixel` · red pixels, the scale fitted so that it matches the chapter's
  cs = 25/3 · Σ 1/d over 3 rays (see `controller.rl.sensing`); a real Khepera has no colour
  range sensor.

`RLConfig.chapter()` is the chapter's method instead (`khepera rl train --regime chapter`):
cs from the simulator's 24 colour range rays over 160° (`cs_source` "range", simulation only),
proximity unscaled (σ = 0.5 on the chapter's scale), cs linear, act_A = Σcs with no ceiling
(the chapter gives no gain: "act_A is proportional to the above sum"; we take 1), plain greedy,
no mirrored transitions, a collision the body's contact (`contact_threshold`, no margin) and
module A's cost the red reward and the turn cost only. Where the chapter is silent both modes
keep our choice: η = 0.3, "activated" proximity = a reading above 0.05, a turn in place is never
a collision, module A pays the turn cost too. `CHAPTER_CHANGES` names each of our changes as
the fields that make it, for the ablation (`bench/rl_ablation.py`; `bench/RESULTS.md`, issue
14, measures each alone on the chapter mode and left out of the default: the default needs the
committed turns and the act_A ceiling, the others move nothing beyond 3 seeds' intervals).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from controller.rl.rbf import ABAFParams
from controller.rl.weariness import WearinessParams

Inputs = Literal["proximity", "colour", "both"]
ColourInput = Literal["linear", "log"]
ColourSource = Literal["camera", "range"]
Regime = Literal["default", "chapter"]
REGIMES: tuple[Regime, ...] = ("default", "chapter")

#: the chapter's method where it says one, as overrides of the defaults (see the docstring)
_CHAPTER: dict[str, object] = {
    "cs_source": "range", "ps_input_scale": 1.0, "cs_input": "linear", "act_a_gain": 1.0,
    "act_a_max": None, "commit_turns": False, "mirror_transitions": False,
    "collision_threshold": 0.97, "a_collision_cost": 0.0}

#: each of the project's changes to the chapter's method: name → the fields that make it
CHAPTER_CHANGES: dict[str, tuple[str, ...]] = {
    "camera_cs": ("cs_source",),
    "proximity_x2": ("ps_input_scale",),
    "log_cs": ("cs_input",),
    "act_a_gain_ceiling": ("act_a_gain", "act_a_max"),
    "committed_turns": ("commit_turns",),
    "mirrored_a": ("mirror_transitions",),
    "collision_margin": ("collision_threshold",),
    "a_collision_cost": ("a_collision_cost",),
}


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
    a_collision_cost: float = Field(1.0, ge=0, description="collision cost seen by module A "
                                    "where it is active")
    # module activations (chapter; the thresholds are ours)
    proximity_active: float = Field(0.05, ge=0, le=1, description="normalised reading")
    act_c_idle: float = Field(0.01, gt=0)
    act_a_min_sum: float = Field(0.1, ge=0)
    act_a_gain: float = Field(0.2, gt=0, description="act_A per unit of Σcs")
    act_a_max: float | None = Field(0.15, gt=0, description="ceiling of act_A before the "
                                    "weariness factor (None: none)")
    # greedy choice (ours): never reverse a turn on the very next step; a reactive greedy policy
    # otherwise dithers left-right-left where two neighbouring states prefer opposite turns
    commit_turns: bool = True
    # inputs and sensing (ours)
    c_inputs: Inputs = "proximity"
    a_inputs: Inputs = "colour"
    cs_input: ColourInput = Field("log", description="cs → network input: scale · cs or "
                                  "scale · ln(1 + cs / cs_log_ref)")
    cs_input_scale: float = Field(1.0, gt=0, description="cs → network input")
    cs_log_ref: float = Field(0.1, gt=0, description="cs where the log input bends")
    mirror_transitions: bool = Field(True, description="module A also learns each exploration "
                                     "step's left-right mirror image")
    ps_input_scale: float = Field(2.0, gt=0, description="normalised proximity → network input")
    collision_threshold: float = Field(0.8, gt=0, le=1, description="learning's collision margin")
    collision_sensors: tuple[int, ...] = Field((0, 1, 2, 3, 4, 5), min_length=1,
                                               description="proximity indices a forward step "
                                               "can run into (docs/protocol.md order)")
    contact_threshold: float = Field(0.97, gt=0, le=1, description="evaluation's contact test")
    red_min: int = Field(100, ge=0, le=255, description="minimum R of a red pixel")
    red_ratio: float = Field(1.6, ge=1, description="R must exceed ratio · G and ratio · B")
    cs_per_pixel: float = Field(0.176, gt=0, description="cs per weighted red pixel")
    colour_arc_deg: float = Field(160.0, gt=0, lt=180, description="the colour rays' arc")
    cs_source: ColourSource = Field("camera", description="cs from the camera's red mask, or "
                                    "(simulation only) the chapter's colour range rays")

    @classmethod
    def chapter(cls, **overrides: object) -> RLConfig:
        """The chapter's method (the module docstring says what that is and where it is ours)."""
        return cls.model_validate({**_CHAPTER, **overrides})

    @classmethod
    def for_regime(cls, regime: str, **overrides: object) -> RLConfig:
        if regime == "chapter":
            return cls.chapter(**overrides)
        if regime != "default":
            raise ValueError(f"regime must be one of {', '.join(REGIMES)}, got {regime!r}")
        return cls.model_validate(overrides)

    def with_change(self, change: str) -> RLConfig:
        """This config with one of `CHAPTER_CHANGES` set to the project's default values."""
        default = RLConfig()
        fields = CHAPTER_CHANGES[change]
        return self.model_copy(update={f: getattr(default, f) for f in fields})

    @property
    def regime(self) -> str:
        """"default" or "chapter" when the config is exactly that preset, else "custom"."""
        if self == RLConfig():
            return "default"
        return "chapter" if self == RLConfig.chapter() else "custom"

    @model_validator(mode="after")
    def _order(self) -> RLConfig:
        if self.p2 <= self.p1:
            raise ValueError(f"weariness needs p2 > p1, got p1={self.p1}, p2={self.p2}")
        bad = [i for i in self.collision_sensors if not 0 <= i < 8]
        if bad:
            raise ValueError(f"collision_sensors must be proximity indices 0..7, got {bad}")
        mirror = {5 - i if i < 6 else 13 - i for i in self.collision_sensors}
        if self.mirror_transitions and mirror != set(self.collision_sensors):
            raise ValueError("mirror_transitions needs left-right symmetric collision_sensors, "
                             f"got {self.collision_sensors}")
        return self

    def abaf(self) -> ABAFParams:
        return ABAFParams(self.sigma, self.theta_e, self.theta_a, self.eta, self.gamma)

    def weariness(self) -> WearinessParams:
        return WearinessParams(self.epsilon, self.p1, self.p2)
