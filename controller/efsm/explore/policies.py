"""Decisions at branching points: the chapter's random ones, and two that cover faster.

A policy sees only what the robot knows: the rows (s, d, a) recorded so far, the current
(s, d), and the on-line ensemble's predictions (members' rollouts of every program from here).

- `random`: a fair coin (the chapter's exploration).
- `balanced`: the decision tried least often in the robot's situation as it can tell it — its
  last `memory` output symbols and the decisions between them; ties by the coin.
- `directed`: count-based exploration with lookahead (the E3 / R-max idea on what the robot
  can tell): the empirical graph of situations (as for `balanced`) and the situations each
  decision led to; where the current situation's decisions are no less tried than the least
  tried situation known, the first decision of the shortest path in that graph to a situation
  that is (so the robot heads for rarely visited places); otherwise as `balanced`.
- `uncertain`: the decision whose outcome the ensemble's members disagree on most (variance
  across members of the predicted (s, d), averaged over the next `lookahead` BPs of every
  program starting with that decision); `balanced` until a model exists, and where the
  members agree on both decisions (difference under `tie`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.models.forecaster import FloatArray

PolicyName = Literal["random", "balanced", "directed", "uncertain"]
POLICIES: tuple[PolicyName, ...] = ("random", "balanced", "directed", "uncertain")


@dataclass(frozen=True)
class Situation:
    """What the robot knows at BP t when it decides."""

    history: FloatArray  # (t, n_s + 2) rows x_0..x_{t−1}
    current: FloatArray  # (n_s + 1,) the observed (s_t, d_t)
    #: (K, 2^H, H, n_s + 1) the members' rollouts of every program of H decisions from here
    #: (`forecaster.all_programs(H)` order), None before the first model
    members: FloatArray | None = None


class Policy(Protocol):
    name: str

    def decide(self, situation: Situation) -> int: ...


class RandomPolicy:
    name = "random"

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def decide(self, situation: Situation) -> int:
        return int(self.rng.integers(0, 2))


def situation_key(symbols: Sequence[str], decisions: Sequence[int], t: int, memory: int
                  ) -> tuple[str | int, ...]:
    """The last `memory` symbols up to BP t and the decisions between them."""
    lo = max(0, t - memory + 1)
    key: list[str | int] = [symbols[lo]]
    for j in range(lo + 1, t + 1):
        key += [decisions[j - 1], symbols[j]]
    return tuple(key)


class BalancedPolicy:
    name = "balanced"

    def __init__(self, rng: np.random.Generator, scheme: SymbolScheme, memory: int = 2
                 ) -> None:
        if memory < 1:
            raise ValueError(f"memory must be at least 1 symbol, got {memory}")
        self.rng, self.scheme, self.memory = rng, scheme, memory

    def counts(self, situation: Situation) -> tuple[int, int]:
        """How often 0 and 1 were decided in earlier situations that look like this one."""
        n_s = len(self.scheme.channels)
        rows = situation.history
        symbols = [self.scheme.symbol(r[:n_s]) for r in rows] + \
            [self.scheme.symbol(situation.current[:n_s])]
        decisions = [int(r[-1]) for r in rows]
        t = len(rows)
        here = situation_key(symbols, decisions, t, self.memory)
        tried = [0, 0]
        for j in range(t):
            if situation_key(symbols, decisions, j, self.memory) == here:
                tried[decisions[j]] += 1
        return tried[0], tried[1]

    def decide(self, situation: Situation) -> int:
        c0, c1 = self.counts(situation)
        coin = int(self.rng.integers(0, 2))  # drawn every time: one draw per BP, any policy
        return coin if c0 == c1 else int(c1 < c0)


class UncertainPolicy:
    name = "uncertain"

    def __init__(self, rng: np.random.Generator, scheme: SymbolScheme, lookahead: int = 2,
                 tie: float = 1e-4, memory: int = 2) -> None:
        if lookahead < 1:
            raise ValueError(f"lookahead must be at least 1 BP, got {lookahead}")
        self.lookahead, self.tie = lookahead, tie
        self.balanced = BalancedPolicy(rng, scheme, memory)

    def disagreement(self, members: FloatArray) -> tuple[float, float]:
        """Mean variance across members of the predictions after decision 0 and after 1."""
        k_, n_p, steps, _ = members.shape
        if k_ < 2:
            raise ValueError("disagreement needs at least 2 members")
        look = min(self.lookahead, steps)
        var = members[:, :, :look].var(axis=0).mean(axis=(1, 2))  # (P,)
        half = n_p // 2  # programs in binary order: the first half starts with 0
        return float(var[:half].mean()), float(var[half:].mean())

    def decide(self, situation: Situation) -> int:
        if situation.members is None or situation.members.shape[0] < 2:
            return self.balanced.decide(situation)
        u0, u1 = self.disagreement(situation.members)
        if abs(u0 - u1) < self.tie:
            return self.balanced.decide(situation)
        self.balanced.rng.integers(0, 2)  # keep one draw per BP
        return int(u1 > u0)


Key = tuple[str | int, ...]


@dataclass
class SituationGraph:
    """The situations the robot has met, how often each decision was taken in each, and the
    situations each decision led to; `here` is the current one (not yet decided in)."""

    tried: dict[Key, list[int]]
    succ: dict[tuple[Key, int], set[Key]]
    here: Key


def situation_graph(scheme: SymbolScheme, situation: Situation, memory: int
                    ) -> SituationGraph:
    n_s = len(scheme.channels)
    rows = situation.history
    symbols = [scheme.symbol(r[:n_s]) for r in rows] + [scheme.symbol(situation.current[:n_s])]
    decisions = [int(r[-1]) for r in rows]
    t = len(rows)
    keys = [situation_key(symbols, decisions, j, memory) for j in range(t + 1)]
    tried: dict[Key, list[int]] = {}
    succ: dict[tuple[Key, int], set[Key]] = {}
    for j in range(t):
        tried.setdefault(keys[j], [0, 0])[decisions[j]] += 1
        succ.setdefault((keys[j], decisions[j]), set()).add(keys[j + 1])
    tried.setdefault(keys[t], [0, 0])
    return SituationGraph(tried, succ, keys[t])


def situation_tries(scheme: SymbolScheme, rows: FloatArray, memory: int
                    ) -> dict[Key, list[int]]:
    """Every decision recorded in `rows` (s, d, a), counted in its situation."""
    if len(rows) == 0:
        return {}
    g = situation_graph(scheme, Situation(rows[:-1], rows[-1, :-1]), memory)
    g.tried[g.here][int(rows[-1, -1])] += 1
    return g.tried


class DirectedPolicy:
    """See the module docstring. Situations met only in the first `memory` − 1 BPs (shorter
    keys) are not targets; a target not reached within `patience` directed decisions is given
    up until the robot happens to meet it again (it may be an artefact of the start, or the
    empirical graph's aliasing may keep misleading the robot)."""

    name = "directed"

    def __init__(self, rng: np.random.Generator, scheme: SymbolScheme, memory: int = 2,
                 patience: int = 12) -> None:
        if memory < 1 or patience < 1:
            raise ValueError(f"memory and patience must be at least 1, got {memory}, "
                             f"{patience}")
        self.rng, self.scheme, self.memory, self.patience = rng, scheme, memory, patience
        self.abandoned: set[Key] = set()
        self._chasing: tuple[frozenset[Key], int] | None = None

    def targets(self, g: SituationGraph) -> frozenset[Key]:
        """The least tried situations known (fewest tries of their least tried decision)."""
        full = 2 * self.memory - 1
        self.abandoned.discard(g.here)  # met again: a target once more
        need = {k: min(c) for k, c in g.tried.items()
                if len(k) == full and k not in self.abandoned}
        if not need:
            return frozenset()
        low = min(need.values())
        return frozenset(k for k, v in need.items() if v == low)

    def decide(self, situation: Situation) -> int:
        g = situation_graph(self.scheme, situation, self.memory)
        coin = int(self.rng.integers(0, 2))  # drawn every time: one draw per BP, any policy
        targets = self.targets(g)
        options = [0, 1]
        if g.here in targets or not targets:
            self._chasing = None
        else:
            options = nearest(g, targets) or options
            self._chase(targets)
        c = g.tried[g.here]
        if len(options) == 1:
            return options[0]
        return coin if c[0] == c[1] else int(c[1] < c[0])

    def _chase(self, targets: frozenset[Key]) -> None:
        """Count decisions taken toward the same targets; give them up after `patience`."""
        n = self._chasing[1] + 1 if self._chasing is not None and \
            self._chasing[0] == targets else 1
        self._chasing = (targets, n)
        if n > self.patience:
            self.abandoned |= targets
            self._chasing = None


def nearest(g: SituationGraph, targets: frozenset[Key]) -> list[int]:
    """The decisions here whose paths in the empirical graph meet a target in the fewest
    decisions (breadth-first, each decision's successors as seen); [] if none does."""
    frontier = {a: set(g.succ.get((g.here, a), ())) for a in (0, 1)}
    seen = {a: set(frontier[a]) for a in (0, 1)}
    while frontier[0] or frontier[1]:
        hit = [a for a in (0, 1) if frontier[a] & targets]
        if hit:
            return hit
        for a in (0, 1):
            step = {k2 for k in frontier[a] for b in (0, 1) for k2 in g.succ.get((k, b), ())}
            frontier[a] = step - seen[a]
            seen[a] |= frontier[a]
    return []


def make_policy(name: str, seed: int, scheme: SymbolScheme) -> Policy:
    rng = np.random.default_rng(seed)
    if name == "random":
        return RandomPolicy(rng)
    if name == "balanced":
        return BalancedPolicy(rng, scheme)
    if name == "directed":
        return DirectedPolicy(rng, scheme)
    if name == "uncertain":
        return UncertainPolicy(rng, scheme)
    raise ValueError(f"policy {name!r}: expected one of {', '.join(POLICIES)}")
