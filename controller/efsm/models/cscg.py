"""A clone-structured cognitive graph (CSCG) baseline over the same (symbol, decision) sequences.

After George et al., "Clone-structured graph representations enable flexible learning and
vicarious evaluation of cognitive maps", Nature Communications 12, 2392 (2021): an
action-conditioned hidden Markov model whose hidden states are *clones* of the output symbols.
Each hidden state emits exactly one symbol, so the same output seen at two places of the arena
can be told apart by which clone the context selects. The transitions T[a, i, j] are learned by
Baum–Welch EM with a pseudocount (soft counts), then sharpened by a few rounds of Viterbi
training, as in the paper. The distance d to the next BP is predicted per learned transition:
the posterior-weighted mean of the d that followed it in the training run.

Prediction is the Bayes filter: the history's symbols and decisions give a belief over hidden
states, and a program is rolled out by propagating the belief through T[a] without feeding the
guessed symbols back, so the k-step prediction is the most likely symbol k BPs on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller.efsm.data.dataset import EfsmDataset
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.models.forecaster import FloatArray, IntArray

_TINY = 1e-300  # guards a division by a belief that a wrong model drove to zero


@dataclass(frozen=True)
class CscgConfig:
    #: 16, not 8: on four generated N = 10, K = 3 layouts (bench/scale.py seeds 1-4) 16 clones
    #: gave h5 0.79 / 0.91 / 0.61 / 0.76 against 8's 0.73 / 0.81 / 0.65 / 0.70; at N = 3 the two
    #: are equal (bench/RESULTS.md, issue 15, round 8). Choosing by the likelihood of the run's
    #: last fifth picked 32, 8 and 8 there: no better than either.
    clones_per_symbol: int = 16
    pseudocount: float = 2e-3
    em_iterations: int = 200
    viterbi_iterations: int = 10
    restarts: int = 2
    tolerance: float = 1e-6  # relative change of the log-likelihood that ends EM
    seed: int = 0

    def __post_init__(self) -> None:
        if self.clones_per_symbol < 1:
            raise ValueError(f"clones_per_symbol must be ≥ 1, got {self.clones_per_symbol}")
        if self.pseudocount <= 0:
            raise ValueError(f"pseudocount must be > 0, got {self.pseudocount}")
        if self.em_iterations < 1 or self.viterbi_iterations < 0 or self.restarts < 1:
            raise ValueError("em_iterations and restarts must be ≥ 1, viterbi_iterations ≥ 0")


@dataclass(frozen=True)
class _Sequence:
    obs: IntArray  # (T,) symbol index at each BP
    actions: IntArray  # (T − 1,) decision taken at BP t
    dist: FloatArray  # (T − 1,) d observed at BP t + 1


class Cscg:
    kind = "cscg"

    def __init__(self, scheme: SymbolScheme, config: CscgConfig | None = None) -> None:
        self.scheme, self.config = scheme, config or CscgConfig()
        self.n_s = len(scheme.channels)
        self.symbols: list[str] = []
        self.proto = np.zeros((0, self.n_s))  # (n_symbols, n_s) mean s of each symbol
        self.state_obs = np.zeros(0, dtype=np.int64)  # (n_states,) symbol of each clone
        self.T = np.zeros((2, 0, 0))  # (2, n_states, n_states), rows sum to 1 per action
        self.D = np.zeros((2, 0, 0))  # mean d after each transition
        self.d_default = 0.0
        self.log_likelihood = -np.inf

    # -- fitting --------------------------------------------------------------------------

    def fit(self, data: EfsmDataset) -> Cscg:
        seq = self._encode(data)
        cfg = self.config
        self.state_obs = np.repeat(np.arange(len(self.symbols)), cfg.clones_per_symbol)
        rng = np.random.default_rng(cfg.seed)
        best: tuple[float, FloatArray] | None = None
        for _ in range(cfg.restarts):
            counts = rng.random((2, len(self.state_obs), len(self.state_obs)))
            ll = -np.inf
            for _ in range(cfg.em_iterations):
                transitions = self._normalise(counts, cfg.pseudocount)
                counts, _, new_ll = self._expected_counts(transitions, seq)
                if np.isfinite(ll) and abs(new_ll - ll) <= cfg.tolerance * abs(ll):
                    break
                ll = new_ll
            if best is None or ll > best[0]:
                best = (ll, counts)
        assert best is not None
        counts = best[1]
        transitions = self._normalise(counts, cfg.pseudocount)
        for _ in range(cfg.viterbi_iterations):
            hard = self._viterbi_counts(transitions, seq)
            new = self._normalise(hard, cfg.pseudocount)
            if np.allclose(new, transitions):
                break
            transitions = new
        self.T = transitions
        counts, dsum, self.log_likelihood = self._expected_counts(self.T, seq)
        self.D = np.where(counts > 1e-9, dsum / np.maximum(counts, 1e-9), self.d_default)
        return self

    def _encode(self, data: EfsmDataset) -> _Sequence:
        x = data.inputs()
        if len(x) < 2:
            raise ValueError(f"a CSCG needs at least 2 BPs, the dataset has {len(x)}")
        n_s = self.n_s
        names = [self.scheme.symbol(r[:n_s]) for r in x]
        self.symbols = sorted(set(names))
        index = {s: i for i, s in enumerate(self.symbols)}
        obs = np.array([index[s] for s in names], dtype=np.int64)
        self.proto = np.array([x[obs == i, :n_s].mean(axis=0) for i in range(len(self.symbols))])
        self.d_default = float(x[1:, n_s].mean())
        return _Sequence(obs, x[:-1, -1].astype(np.int64), x[1:, n_s].astype(np.float64))

    @staticmethod
    def _normalise(counts: FloatArray, pseudocount: float) -> FloatArray:
        t = counts + pseudocount
        out: FloatArray = t / t.sum(axis=2, keepdims=True)
        return out

    def _emits(self, symbol: int) -> FloatArray:
        out: FloatArray = (self.state_obs == symbol).astype(np.float64)
        return out

    def _blocks(self, transitions: FloatArray, seq: _Sequence) -> FloatArray:
        """(T − 1, C, C) the transitions from the clones of o_t to those of o_{t+1} under a_t:
        every other entry meets an emission of zero, so the passes need only these."""
        n_sym, c = len(self.symbols), self.config.clones_per_symbol
        t5 = transitions.reshape(2, n_sym, c, n_sym, c)
        out: FloatArray = t5[seq.actions, seq.obs[:-1], :, seq.obs[1:], :]
        return out

    def _expected_counts(self, transitions: FloatArray, seq: _Sequence
                         ) -> tuple[FloatArray, FloatArray, float]:
        """E step: expected transition counts, the d-weighted counts, and the log-likelihood."""
        blocks = self._blocks(transitions, seq)
        steps, c = blocks.shape[0], blocks.shape[1]
        alpha = np.empty((steps + 1, c))
        alpha[0] = 1.0 / c
        ll = 0.0
        for t in range(steps):
            a = alpha[t] @ blocks[t]
            z = max(float(a.sum()), _TINY)
            ll += float(np.log(z))
            alpha[t + 1] = a / z
        beta = np.empty((steps + 1, c))
        beta[steps] = 1.0
        for t in range(steps - 1, -1, -1):
            b = blocks[t] @ beta[t + 1]
            beta[t] = b / max(float(b.max()), _TINY)
        xi = alpha[:-1, :, None] * blocks * beta[1:, None, :]
        xi /= np.maximum(xi.sum(axis=(1, 2), keepdims=True), _TINY)
        counts = np.zeros_like(transitions)
        dsum = np.zeros_like(transitions)
        self._scatter(counts, xi, seq)
        self._scatter(dsum, xi * seq.dist[:, None, None], seq)
        return counts, dsum, ll

    def _scatter(self, target: FloatArray, per_step: FloatArray, seq: _Sequence) -> None:
        """Adds each step's (C, C) block into the full (2, n, n) array where it belongs."""
        c = self.config.clones_per_symbol
        k = np.arange(c)
        rows = (seq.obs[:-1, None] * c + k)[:, :, None]
        cols = (seq.obs[1:, None] * c + k)[:, None, :]
        np.add.at(target, (seq.actions[:, None, None], rows, cols), per_step)

    def _viterbi_counts(self, transitions: FloatArray, seq: _Sequence) -> FloatArray:
        """Hard counts of the single most likely clone path."""
        log_b = np.log(np.maximum(self._blocks(transitions, seq), _TINY))
        steps, c = log_b.shape[0], log_b.shape[1]
        delta = np.zeros(c)
        back = np.zeros((steps, c), dtype=np.int64)
        for t in range(steps):
            scores = delta[:, None] + log_b[t]
            back[t] = scores.argmax(axis=0)
            delta = scores.max(axis=0)
        clone = np.empty(steps + 1, dtype=np.int64)
        clone[-1] = int(delta.argmax())
        for t in range(steps - 1, -1, -1):
            clone[t] = back[t, clone[t + 1]]
        path = seq.obs * c + clone
        counts = np.zeros_like(transitions)
        np.add.at(counts, (seq.actions, path[:-1], path[1:]), 1.0)
        return counts

    # -- prediction -----------------------------------------------------------------------

    def belief(self, history: FloatArray, current: FloatArray) -> FloatArray:
        """(n_states,) filtered belief after the history's BPs and the current symbol."""
        if not self.symbols:
            raise ValueError("CSCG is not fitted: call fit(dataset) first")
        hist = np.asarray(history, dtype=np.float64).reshape(-1, self.n_s + 2)
        b = np.full(len(self.state_obs), 1.0 / len(self.state_obs))
        for row in hist:
            b = self._condition(b, row[: self.n_s])
            b = b @ self.T[int(row[-1])]
        return self._condition(b, np.asarray(current)[: self.n_s])

    def _condition(self, b: FloatArray, s: FloatArray) -> FloatArray:
        name = self.scheme.symbol(s)
        if name not in self.symbols:  # never seen in training: the evidence says nothing
            return b
        emits = self._emits(self.symbols.index(name))
        post: FloatArray = b * emits
        z = float(post.sum())
        # A symbol the model thought impossible here: start over among its clones.
        return post / z if z > _TINY else emits / emits.sum()

    def sequence_predictions(self, data: EfsmDataset) -> FloatArray:
        """(T − 1, n_s + 1) each BP's (s, d) predicted one step ahead from all before it."""
        x = data.inputs()
        b = np.full(len(self.state_obs), 1.0 / max(1, len(self.state_obs)))
        out = np.empty((len(x) - 1, self.n_s + 1))
        for t in range(len(x) - 1):
            b = self._condition(b, x[t, : self.n_s])
            roll = CscgRollout(self, b[None, :])
            out[t] = roll.step(np.array([int(x[t, -1])], dtype=np.int64))[0]
            b = roll.beliefs[0]
        return out

    def start(self, history: FloatArray, current: FloatArray) -> CscgRollout:
        return CscgRollout(self, self.belief(history, current)[None, :])


class CscgRollout:
    def __init__(self, model: Cscg, beliefs: FloatArray) -> None:
        self.model, self.beliefs = model, beliefs

    @property
    def size(self) -> int:
        return len(self.beliefs)

    def step(self, decisions: IntArray) -> FloatArray:
        m = self.model
        acts = np.asarray(decisions, dtype=np.int64)
        if acts.shape != (self.size,):
            raise ValueError(f"decisions must have shape ({self.size},), got {acts.shape}")
        joint = self.beliefs[:, :, None] * m.T[acts]  # (B, i, j)
        nxt = joint.sum(axis=1)  # (B, j)
        mass = np.maximum(joint.sum(axis=(1, 2)), _TINY)
        d = (joint * m.D[acts]).sum(axis=(1, 2)) / mass
        by_symbol = np.zeros((self.size, len(m.symbols)))
        np.add.at(by_symbol.T, m.state_obs, nxt.T)
        out = np.empty((self.size, m.n_s + 1))
        out[:, : m.n_s] = m.proto[by_symbol.argmax(axis=1)]
        out[:, m.n_s] = d
        self.beliefs = nxt / np.maximum(nxt.sum(axis=1, keepdims=True), _TINY)
        return out

    def select(self, rows: IntArray) -> CscgRollout:
        return CscgRollout(self.model, self.beliefs[np.asarray(rows, dtype=np.int64)].copy())
