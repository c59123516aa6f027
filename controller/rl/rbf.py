"""Normalised RBF network whose Gaussians are allocated on line (ABA-F, the chapter's eqs. 2-5).

Q is a *cost*: the target of a transition is `g + γ · min_a' Q(x', a')` and greedy is argmin.
Gaussians have a fixed size: `M_i = I / σ` for every i, so `Φ_i(x) = exp(−‖x − c_i‖² / 2σ²)`.
Centres and weights live in arrays that grow by doubling, so allocation is amortised O(1) and
evaluation is one vectorised pass over all Gaussians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ABAFParams:
    """The chapter's ABA-F parameters; η is our choice (the chapter does not give it)."""

    sigma: float = 0.5  # Gaussian width, in input units
    theta_e: float = 0.02  # |TD error| above which a new Gaussian may be allocated
    theta_a: float = 0.1  # allocate only if no Φ_i(x) exceeds this
    eta: float = 0.3  # learning step of the weight update (our choice)
    gamma: float = 0.85  # discount factor

    def __post_init__(self) -> None:
        if self.sigma <= 0:
            raise ValueError(f"sigma must be > 0, got {self.sigma}")
        if not 0 < self.theta_a < 1:
            raise ValueError(f"theta_a must be in (0, 1), got {self.theta_a}")
        if self.theta_e < 0:
            raise ValueError(f"theta_e must be >= 0, got {self.theta_e}")
        if not 0 < self.eta <= 1:
            raise ValueError(f"eta must be in (0, 1], got {self.eta}")
        if not 0 <= self.gamma < 1:
            raise ValueError(f"gamma must be in [0, 1), got {self.gamma}")


@dataclass(frozen=True)
class Update:
    """What one learning step did (for logs, plots and tests)."""

    td_error: float
    allocated: bool


class RBFNetwork:
    """Q_a(x) = Σ_i w[a, i] · b_i(x) with b_i = Φ_i / Σ_j Φ_j, for `n_actions` actions."""

    def __init__(self, n_inputs: int, n_actions: int, params: ABAFParams | None = None,
                 capacity: int = 64) -> None:
        if n_inputs < 1 or n_actions < 1:
            raise ValueError(f"need n_inputs >= 1 and n_actions >= 1, got {n_inputs}, {n_actions}")
        self.n_inputs = n_inputs
        self.n_actions = n_actions
        self.params = params or ABAFParams()
        self._centres = np.zeros((max(1, capacity), n_inputs))
        self._weights = np.zeros((n_actions, max(1, capacity)))
        self._n = 0
        self._inv_two_var = 1.0 / (2.0 * self.params.sigma ** 2)

    @property
    def size(self) -> int:
        """Number of Gaussians allocated so far."""
        return self._n

    @property
    def centres(self) -> FloatArray:
        return self._centres[: self._n]

    @property
    def weights(self) -> FloatArray:
        """(n_actions, size) output weights."""
        return self._weights[:, : self._n]

    def _check(self, x: FloatArray) -> FloatArray:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (self.n_inputs,):
            raise ValueError(f"input must have shape ({self.n_inputs},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"input contains non-finite values: {x}")
        return x

    def activations(self, x: FloatArray) -> FloatArray:
        """Φ_i(x) for every Gaussian (unnormalised, each in (0, 1])."""
        x = self._check(x)
        diff = self.centres - x
        sq: FloatArray = np.einsum("ij,ij->i", diff, diff)
        return np.exp(-sq * self._inv_two_var)

    @staticmethod
    def normalise(phi: FloatArray) -> FloatArray:
        """b_i = Φ_i / Σ_j Φ_j; all zeros when nothing responds (far from every centre)."""
        total = float(phi.sum())
        return phi / total if total > 0.0 else np.zeros(phi.shape)

    def basis(self, x: FloatArray) -> FloatArray:
        return self.normalise(self.activations(x))

    def q_from_basis(self, b: FloatArray) -> FloatArray:
        return self.weights @ b

    def q(self, x: FloatArray) -> FloatArray:
        """Q(x, a) for every action; zeros before the first Gaussian exists."""
        return self.q_from_basis(self.basis(x))

    def greedy(self, x: FloatArray) -> int:
        """The action of minimal cost."""
        return int(np.argmin(self.q(x)))

    def _grow(self) -> None:
        cap = self._centres.shape[0] * 2
        centres = np.zeros((cap, self.n_inputs))
        centres[: self._n] = self.centres
        weights = np.zeros((self.n_actions, cap))
        weights[:, : self._n] = self.weights
        self._centres, self._weights = centres, weights

    def add_gaussian(self, centre: FloatArray, weights: FloatArray) -> None:
        if self._n == self._centres.shape[0]:
            self._grow()
        self._centres[self._n] = self._check(centre)
        self._weights[:, self._n] = weights
        self._n += 1

    def learn(self, x: FloatArray, action: int, cost: float, x_next: FloatArray) -> Update:
        """One ABA-F step for the transition (x, action, cost, x_next).

        A Gaussian is added at x only when |TD| > θ_e *and* no Φ_i(x) > θ_a; its weights start
        at the current Q(x), except the taken action's, which starts at the target (so the new
        unit is consistent with what is known and carries what was just learned). Otherwise
        Δw[a, i] = η · TD · b_i(x).
        """
        if not 0 <= action < self.n_actions:
            raise ValueError(f"action must be in 0..{self.n_actions - 1}, got {action}")
        p = self.params
        phi = self.activations(x)
        b = self.normalise(phi)
        q = self.q_from_basis(b)
        target = cost + p.gamma * float(np.min(self.q(x_next)))
        td = target - float(q[action])
        if abs(td) > p.theta_e and (phi.size == 0 or float(phi.max()) < p.theta_a):
            new_w = q.copy()
            new_w[action] = target
            self.add_gaussian(np.asarray(x, dtype=np.float64), new_w)
            return Update(td, True)
        self._weights[action, : self._n] += p.eta * td * b
        return Update(td, False)

    def load_state(self, centres: FloatArray, weights: FloatArray) -> None:
        """Replace all Gaussians (used by the model file loader)."""
        centres = np.asarray(centres, dtype=np.float64)
        weights = np.asarray(weights, dtype=np.float64)
        n = centres.shape[0]
        if centres.shape != (n, self.n_inputs) or weights.shape != (self.n_actions, n):
            raise ValueError(f"expected centres ({n}, {self.n_inputs}) and weights "
                             f"({self.n_actions}, {n}), got {centres.shape} and {weights.shape}")
        if not (np.all(np.isfinite(centres)) and np.all(np.isfinite(weights))):
            raise ValueError("centres or weights contain non-finite values")
        cap = max(1, n)
        self._centres = np.zeros((cap, self.n_inputs))
        self._weights = np.zeros((self.n_actions, cap))
        self._centres[:n] = centres
        self._weights[:, :n] = weights
        self._n = n
