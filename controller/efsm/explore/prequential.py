"""Prequential error and the stopping rule: how well the robot's map predicts what comes next.

At every branching point t the model of that moment predicts, closed loop from what the robot
has seen, the outputs (s, d) of the next k ≤ K BPs for every program of K decisions (the
model's own rollouts, no ground truth). When BP t + k is reached, the prediction made at t for
the decisions actually taken at t..t+k−1 is scored against what the robot then sees: was the
output symbol right, and the squared error of (s, d). Each prediction is thus made before the
decisions it covers were taken and before the BP it names was seen.

Under random decisions the program taken from t is uniform over all 2^K, so the k-step
prequential error is an unbiased sample of the held-out metric (all programs from every start)
at horizon k. A covering policy chooses which programs are tested: measured, `balanced`
made it optimistic (seed 1009: 100 clean BPs at every k, held-out h5 accuracy 0.90).

The stopping rule (`StoppingRule`) asks that, at every horizon k, each of the last `window`
resolved k-step predictions named the right symbol and their mean squared error stays under
`max_mse`. Read as a test: were the error rate at horizon k p, `window` correct predictions in
a row happen with probability at most (1 − p)^window; window = 100 rejects p ≥ 0.03 (the
issue's 0.97) at the 5 % level. Predictions of one horizon overlap in time and a covering
policy chooses which programs are tested, so this is a guide, not a guarantee: with
window = 60 (p ≥ 0.05 at 5 %) and `balanced` decisions, fresh exploration seeds 1001/1007/1009
stopped after 134/166/126 BPs with worst held-out accuracies 0.93/0.97/0.90 (bench/
explore_online.py): too early, hence 100.

That test asks for a deterministic world. Where one decision from one place can end at
several places (the efsm arena's "find another": bench/RESULTS.md, issue 13, round 3), no map
predicts every outcome and the clean run rarely comes: 3 of 5 fresh runs went to the ceiling.
`test="plateau"` also accepts, at a horizon whose window is not clean, a map that is no longer
getting better there: the error rate of the last `window` resolved predictions is no lower
than that of the `window` before by more than `plateau_z` standard errors. It stops when more
exploration of the same kind no longer pays, whatever error rate the world allows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.models.forecaster import FloatArray

StopReason = Literal["rule", "budget"]
RuleTest = Literal["clean", "plateau"]
RULE_TESTS: tuple[RuleTest, ...] = ("clean", "plateau")


@dataclass
class Prequential:
    """Predictions waiting to come true, and the curve of those that did.

    `predict(t, rollouts)` stores the rollouts (2^K, K, n_s + 1) made at BP t over
    `forecaster.all_programs(K)` (None: no model yet); `observe(t, y, decisions)` scores, with
    the observed y_t = (s_t, d_t) and the decisions a_0..a_{t−1} taken so far, every stored
    prediction that names BP t. `errors[t][k−1]` is 1 (wrong symbol), 0 (right) or None
    (nothing predicted BP t from t − k), `squared[t][k−1]` the mean squared error of (s, d).
    """

    scheme: SymbolScheme
    horizon: int = 5
    errors: list[list[int | None]] = field(default_factory=list)
    squared: list[list[float | None]] = field(default_factory=list)
    _made: dict[int, FloatArray] = field(default_factory=dict)

    def predict(self, t: int, rollouts: FloatArray | None) -> None:
        if rollouts is not None:
            if rollouts.shape[:2] != (2**self.horizon, self.horizon):
                raise ValueError(f"rollouts of shape {rollouts.shape}: expected "
                                 f"({2**self.horizon}, {self.horizon}, n)")
            self._made[t] = rollouts
        self._made.pop(t - self.horizon, None)  # nothing of it is pending any more

    def observe(self, t: int, y: FloatArray, decisions: list[int]) -> None:
        if t != len(self.errors):
            raise ValueError(f"BP {t} observed after {len(self.errors)} BPs")
        if len(decisions) < t:
            raise ValueError(f"BP {t} needs the {t} decisions before it, got {len(decisions)}")
        n_s = len(self.scheme.channels)
        truth = self.scheme.symbol(y[:n_s])
        err: list[int | None] = [None] * self.horizon
        sq: list[float | None] = [None] * self.horizon
        for k in range(1, self.horizon + 1):
            made = self._made.get(t - k)
            if made is None:
                continue
            # the program's index in binary order: the k decisions taken, then zeros
            code = 0
            for a in decisions[t - k: t]:
                code = 2 * code + int(a)
            pred = made[code << (self.horizon - k), k - 1]
            err[k - 1] = int(self.scheme.symbol(pred[:n_s]) != truth)
            sq[k - 1] = float(np.mean((pred - y) ** 2))
        self.errors.append(err)
        self.squared.append(sq)

    def as_dict(self) -> dict[str, Any]:
        """The curve for the dataset's meta: per BP and horizon, error and squared error."""
        return {"horizon": self.horizon, "symbol_error": self.errors,
                "squared_error": [[None if v is None else round(v, 6) for v in row]
                                  for row in self.squared]}


@dataclass(frozen=True)
class StoppingRule:
    """Stop when, at every horizon 1..`horizon`, the last `window` k-step predictions all
    named the right symbol (at most `max_errors` wrong) with a mean squared error of at most
    `max_mse`; never before `min_bps` BPs, always at `max_bps` (the ceiling).

    With `cover_tries` n > 0 the robot must also have covered what it has met: every situation
    (`policies.situation_key`) seen at least `cover_seen` times has had each decision tried
    at least n times — a condition on the data, not on the model's luck with the programs
    the policy happened to test.

    With `test="plateau"` a horizon also passes when its last `window` predictions' error rate
    is not below the previous `window`'s by more than `plateau_z` standard errors (module
    docstring), whatever its errors and squared error."""

    window: int = 100
    horizon: int = 5
    max_errors: int = 0
    max_mse: float = 0.01
    min_bps: int = 0
    max_bps: int = 600
    cover_seen: int = 2
    cover_tries: int = 0
    test: RuleTest = "clean"
    plateau_z: float = 1.0

    def __post_init__(self) -> None:
        if self.window < 1 or self.horizon < 1 or self.max_errors < 0 or self.max_mse <= 0 \
                or self.min_bps < 0 or self.max_bps < 1 or self.cover_seen < 1 \
                or self.cover_tries < 0 or self.plateau_z < 0:
            raise ValueError(f"bad stopping rule: {self}")
        if self.test not in RULE_TESTS:
            raise ValueError(f"stopping test {self.test!r}: expected one of "
                             f"{', '.join(RULE_TESTS)}")

    def covered(self, tried: Mapping[Any, Sequence[int]] | None) -> bool:
        """The coverage condition on `tried` (situation → tries of decision 0 and 1)."""
        if self.cover_tries == 0:
            return True
        if tried is None:
            raise ValueError("a rule with cover_tries needs the situations' tries")
        return all(min(c) >= self.cover_tries for c in tried.values()
                   if sum(c) >= self.cover_seen)

    def holds(self, curve: Prequential) -> bool:
        """The rule's condition on the curve so far (ceiling and minimum aside)."""
        if curve.horizon < self.horizon:
            raise ValueError(f"a rule on {self.horizon} horizons needs a curve of as many, "
                             f"has {curve.horizon}")
        for k in range(self.horizon):
            errs = [(e, q) for e, q in zip(
                (row[k] for row in curve.errors), (row[k] for row in curve.squared),
                strict=True) if e is not None and q is not None]
            if not self._clean(errs) and not (
                    self.test == "plateau" and self._flat([e for e, _ in errs])):
                return False
        return True

    def _clean(self, resolved: Sequence[tuple[int, float]]) -> bool:
        last = resolved[-self.window:]
        return len(last) == self.window and sum(e for e, _ in last) <= self.max_errors \
            and float(np.mean([q for _, q in last])) <= self.max_mse

    def _flat(self, errors: Sequence[int]) -> bool:
        """No sign that the error rate is still falling: the last window's rate against the
        window before, two-proportion standard error from their pooled rate."""
        if len(errors) < 2 * self.window:
            return False
        recent = float(np.mean(errors[-self.window:]))
        before = float(np.mean(errors[-2 * self.window:-self.window]))
        pooled = (recent + before) / 2
        # a floor keeps two error-free windows (pooled 0) from needing an exact tie
        se = float(np.sqrt(max(pooled * (1 - pooled), 1e-4) * 2 / self.window))
        return before - recent <= self.plateau_z * se

    def check(self, curve: Prequential, tried: Mapping[Any, Sequence[int]] | None = None
              ) -> StopReason | None:
        """After the BP just observed: why to stop now, or None to go on. `tried`: the
        situations' tries, for the coverage condition."""
        n = len(curve.errors)
        if n >= self.min_bps and self.covered(tried) and self.holds(curve):
            return "rule"
        if n >= self.max_bps:
            return "budget"
        return None

    def as_dict(self) -> dict[str, Any]:
        return {"window": self.window, "horizon": self.horizon, "max_errors": self.max_errors,
                "max_mse": self.max_mse, "min_bps": self.min_bps, "max_bps": self.max_bps,
                "cover_seen": self.cover_seen, "cover_tries": self.cover_tries,
                "test": self.test, "plateau_z": self.plateau_z}
