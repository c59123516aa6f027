"""On-line exploration: the prequential curve, the stopping rule, the covering policies, warm
training on a known machine, determinism, and rounds that do not block the event loop."""

import asyncio
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from controller.cli import app
from controller.efsm.data.dataset import DatasetMeta
from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.evaluation.evaluate import horizon_metrics
from controller.efsm.explore.online import (
    DEFAULT_STOP_TEST,
    Learner,
    OnlineConfig,
    explore_online,
    rule_for,
)
from controller.efsm.explore.policies import (
    BalancedPolicy,
    Situation,
    UncertainPolicy,
    make_policy,
)
from controller.efsm.explore.prequential import Prequential, StoppingRule
from controller.efsm.explore.synthetic import GraphAgent
from controller.efsm.models.forecaster import all_programs
from controller.efsm.models.train import TrainConfig
from controller.efsm.truth.graph import chapter_graph

SCHEME = SymbolScheme()
RED_O, GREEN_R, BLUE_R = (0.5, 0.0, 0.0, 0.3), (0.0, 1.0, 0.0, 0.2), (0.0, 0.0, 1.0, 0.4)
#: small enough for a test, large enough to learn the chapter machine
SMALL = OnlineConfig(first_at=20, every=10, first_iterations=1000, round_iterations=200,
                     final_iterations=500,
                     train=TrainConfig(members=4, keep=2, select_at=0.1))


def curve_of(rows: list[list[int | None]], sq: float = 0.001) -> Prequential:
    c = Prequential(SCHEME, 5)
    c.errors = [list(r) for r in rows]
    c.squared = [[None if e is None else sq for e in r] for r in rows]
    return c


def resolved(n: int, first: int = 10) -> list[list[int | None]]:
    """n BPs, a model from BP `first` on, every prediction right: horizon k resolves from
    BP first + k."""
    return [[0 if t >= first + k else None for k in range(1, 6)] for t in range(n)]


def first_stop(rows: list[list[int | None]], rule: StoppingRule, sq: float = 0.001
               ) -> tuple[int, str] | None:
    for n in range(1, len(rows) + 1):
        why = rule.check(curve_of(rows[:n], sq))
        if why is not None:
            return n, why
    return None


def test_rule_stops_once_every_horizon_has_a_clean_window() -> None:
    rule = StoppingRule(window=10, max_bps=500)
    # horizon 5 first resolves at BP 15; its 10th clean prediction is BP 24, the 25th BP
    assert first_stop(resolved(60), rule) == (25, "rule")


def test_rule_never_stops_before_window_bps() -> None:
    rule = StoppingRule(window=30, max_bps=500)
    stop = first_stop(resolved(100, first=0), rule)
    assert stop is not None and stop[0] >= 30 and stop[1] == "rule"


def test_an_error_at_one_horizon_restarts_its_window() -> None:
    rows = resolved(80)
    rows[20][2] = 1  # one wrong 3-step prediction at BP 20
    stop = first_stop(rows, StoppingRule(window=10, max_bps=500))
    assert stop == (31, "rule")  # BPs 21..30 clean at horizon 3: stop after the 31st BP
    assert first_stop(rows, StoppingRule(window=10, max_errors=1, max_bps=500)) == (25, "rule")


def test_rule_respects_the_ceiling_and_the_minimum() -> None:
    bad = [[1] * 5 for _ in range(100)]
    assert first_stop(bad, StoppingRule(window=10, max_bps=50)) == (50, "budget")
    assert first_stop(resolved(100), StoppingRule(window=10, min_bps=40)) == (40, "rule")
    # low symbol error but a large squared error is not enough
    assert first_stop(resolved(100), StoppingRule(window=10, max_bps=70), sq=0.05) == \
        (70, "budget")


def falling_then_flat(n: int) -> list[list[int | None]]:
    """Horizon k resolves from BP 10 + k; of its resolved predictions i = 0, 1, ... the first 20
    are wrong, after them every fifth (i % 5 == 0): a map that learns, then an error rate of
    0.2 that no map can beat (a world with several outcomes per decision)."""
    def wrong(i: int) -> int:
        return int(i < 20 or i % 5 == 0)
    return [[wrong(t - 10 - k) if t >= 10 + k else None for k in range(1, 6)]
            for t in range(n)]


def test_plateau_rule_stops_when_the_error_rate_stops_falling() -> None:
    rows = falling_then_flat(200)
    # windows of 20, z = 1. With 40 + j resolved, the window before holds (20 − j) of the
    # first errors plus the every-fifth ones among i = 20..19 + j, the last window 4 (0.2);
    # flat when (before − 0.2) ≤ sqrt(p(1 − p) · 2/20) for the pooled p: j = 17: 0.35 − 0.2 =
    # 0.15 > 0.141, j = 18: 0.30 − 0.2 = 0.10 ≤ 0.137. Horizon 5 has 58 resolved (j = 18) at
    # BP 72 (15 + 57), when horizons 1–4 (59–62 resolved) are flat too: stop after BP 73.
    plateau = StoppingRule(window=20, test="plateau", max_bps=500)
    assert first_stop(rows, plateau) == (73, "rule")
    # the clean test never sees 20 right in a row, and the plateau test does not look at
    # the squared error
    assert first_stop(rows, StoppingRule(window=20, max_bps=150)) == (150, "budget")
    assert first_stop(rows, plateau, sq=0.5) == (73, "rule")
    # a stricter z waits for the windows to differ less: j = 19 gives 0.25 − 0.2 = 0.05
    # (se 0.132), so z = 0.4 (0.053) stops one BP later, z = 0 only at equal rates (j = 20)
    assert first_stop(rows, replace(plateau, plateau_z=0.4)) == (74, "rule")
    assert first_stop(rows, replace(plateau, plateau_z=0.0)) == (75, "rule")


def test_plateau_rule_needs_two_full_windows_and_keeps_the_clean_test() -> None:
    every_fifth: list[list[int | None]] = [[int(t % 5 == 0)] * 5 for t in range(40)]
    plateau = StoppingRule(window=20, test="plateau")
    assert first_stop(every_fifth[:39], plateau) is None  # 39 resolved: one window and 19
    assert first_stop(every_fifth, plateau) == (40, "rule")  # two of 4 errors each
    # a clean window still stops it, as early as the clean test alone would
    assert first_stop(resolved(60), plateau) == first_stop(resolved(60),
                                                           StoppingRule(window=20)) == (35, "rule")
    with pytest.raises(ValueError, match="stopping test 'flat'"):
        StoppingRule(test="flat")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="bad stopping rule"):
        StoppingRule(test="plateau", plateau_z=-1.0)


def test_rule_for_defaults_to_the_plateau_test_and_keeps_fixed_budgets_fixed(
        tmp_path: Path) -> None:
    assert rule_for(None).test == DEFAULT_STOP_TEST == "plateau"
    assert rule_for(None, 300, "clean") == StoppingRule(max_bps=300)
    fixed = rule_for(101, test="plateau")  # the chapter's budget: never stopped early
    assert first_stop([[0] * 5 for _ in range(101)], fixed) == (101, "budget")
    res = CliRunner().invoke(app, ["efsm", "explore", "--arena", "efsm", "--stop-test", "flat",
                                   "--out", str(tmp_path / "d.json")])
    assert res.exit_code == 2 and "--stop-test 'flat'" in res.output
    assert not (tmp_path / "d.json").exists()


def test_prequential_scores_the_prediction_of_the_program_taken() -> None:
    """Every program predicts blue reached except the one actually taken: zero error."""
    taken = [1, 0, 1, 1, 0, 0, 1, 0, 1, 1]
    truth = [GREEN_R if a else RED_O for a in taken]  # what each BP shows
    c = Prequential(SCHEME, 3)
    programs = all_programs(3)
    for t in range(len(taken)):
        c.observe(t, np.array(truth[t]), taken[:t])
        roll = np.tile(np.array(BLUE_R), (8, 3, 1))
        for p, prog in enumerate(programs):
            for j in range(3):  # step j + 1 names BP t + j + 1: right if prog starts as taken
                if t + j + 1 < len(taken) and list(prog[: j + 1]) == taken[t: t + j + 1]:
                    roll[p, j] = truth[t + j + 1]
        c.predict(t, roll)
    assert c.errors[0] == [None, None, None]
    assert all(e == 0 for row in c.errors[3:] for e in row)
    assert c.errors[1] == [0, None, None] and c.errors[2] == [0, 0, None]


def test_prequential_counts_a_wrong_symbol() -> None:
    c = Prequential(SCHEME, 1)
    c.observe(0, np.array(RED_O), [])
    c.predict(0, np.array([[BLUE_R], [GREEN_R]]))  # after 0: blue, after 1: green
    c.observe(1, np.array(GREEN_R), [0])
    assert c.errors[1] == [1]  # decision 0 was taken, blue was predicted, green came
    assert c.squared[1][0] == pytest.approx(np.mean((np.array(BLUE_R) - GREEN_R) ** 2))


def _rows(seq: list[tuple[tuple[float, ...], int]]) -> np.ndarray:
    return np.array([[*s, a] for s, a in seq])


def test_balanced_takes_the_decision_least_tried_here() -> None:
    # situation (red observed, 1, green reached) seen with 0 twice and 1 once
    hist = [(RED_O, 1), (GREEN_R, 0), (RED_O, 1), (GREEN_R, 0), (RED_O, 1), (GREEN_R, 1),
            (BLUE_R, 0), (GREEN_R, 1), (BLUE_R, 0), (GREEN_R, 1), (RED_O, 1)]
    here = Situation(_rows(hist), np.array(GREEN_R))
    policy = BalancedPolicy(np.random.default_rng(0), SCHEME, memory=2)
    assert policy.counts(here) == (2, 1)
    assert all(policy.decide(here) == 1 for _ in range(10))
    # with one symbol of memory, green reached counts every visit: 2 × 0, 3 × 1
    one = BalancedPolicy(np.random.default_rng(0), SCHEME, memory=1)
    assert one.counts(here) == (2, 3) and one.decide(here) == 0


def test_balanced_breaks_ties_with_its_seeded_coin() -> None:
    here = Situation(np.zeros((0, 5)), np.array(RED_O))  # nothing tried yet: a tie

    def pick(seed: int) -> int:
        return BalancedPolicy(np.random.default_rng(seed), SCHEME).decide(here)

    assert {pick(s) for s in range(20)} == {0, 1}
    assert all(pick(s) == int(np.random.default_rng(s).integers(0, 2)) for s in range(20))


def test_uncertain_takes_the_decision_the_members_disagree_on() -> None:
    members = np.full((4, 4, 2, 4), 0.5)  # 4 members, programs of 2 decisions
    members[:, 2:, 0, 1] = [[0.1], [0.9], [0.2], [0.8]]  # after decision 1: disagreement
    policy = UncertainPolicy(np.random.default_rng(0), SCHEME, lookahead=1)
    u0, u1 = policy.disagreement(members)
    assert u0 == 0 and u1 > 0
    assert policy.decide(Situation(np.zeros((0, 5)), np.array(RED_O), members)) == 1
    members[:, 2:, 0, 1] = 0.5
    members[:, :2, 0, 0] = [[0.1], [0.9], [0.2], [0.8]]
    assert policy.decide(Situation(np.zeros((0, 5)), np.array(RED_O), members)) == 0


async def _online(seed: int, policy: str, rule: StoppingRule, config: OnlineConfig = SMALL
                  ) -> tuple[object, GraphAgent]:
    g = chapter_graph()
    agent = GraphAgent(g, np.random.default_rng(seed), noise_s=0.03, noise_d=0.02)
    res = await explore_online(agent, make_policy(policy, seed, g.scheme),
                               DatasetMeta(source="synthetic:chapter", seed=seed), rule,
                               Learner(replace(config, seed=seed)),
                               labeller=lambda e: (agent.state or "", (0.0, 0.0, 0.0)))
    return res, agent


@pytest.mark.slow
async def test_online_training_learns_the_chapter_machine_and_stops_by_rule() -> None:
    rule = StoppingRule(window=30, max_bps=250)
    res, _ = await _online(3, "balanced", rule)
    assert res.stopped_by == "rule" and res.data.meta.stopped_by == "rule"  # type: ignore
    n = len(res.data)  # type: ignore[attr-defined]
    assert 30 < n < 250 and res.data.meta.branching_points == n  # type: ignore
    curve = res.data.meta.exploration["prequential"]["symbol_error"]  # type: ignore
    assert len(curve) == n and all(e == 0 for row in curve[-30:] for e in row)
    assert sum(e for row in curve[:40] for e in row if e is not None) > 0  # it had to learn
    g = chapter_graph()
    test = g.walk(40, np.random.default_rng(99), noise_s=0.03, noise_d=0.02)

    def truth(t: int, programs: np.ndarray) -> np.ndarray:
        return np.stack([g.truth(test.points[t].state or "", p) for p in programs])

    m = horizon_metrics(res.model, test, truth, 5, range(3, len(test)), SCHEME)  # type: ignore
    assert all(m[h]["symbol_accuracy"] >= 0.95 for h in "12345")


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["random", "uncertain"])
async def test_same_seed_same_run(policy: str) -> None:
    rule = StoppingRule(window=15, max_bps=45)
    config = replace(SMALL, first_iterations=300, round_iterations=50, final_iterations=50)
    (a, _), (b, _) = [await _online(7, policy, rule, config) for _ in range(2)]
    assert a.data.points == b.data.points  # type: ignore[attr-defined]  # decisions too
    assert a.stopped_by == b.stopped_by and a.curve.errors == b.curve.errors  # type: ignore
    for x, y in zip(a.ensemble.stack.arrays(), b.ensemble.stack.arrays(),  # type: ignore
                    strict=True):
        assert np.array_equal(x, y)
    (c, _) = await _online(8, policy, rule, config)
    assert c.data.points != a.data.points  # type: ignore[attr-defined]


@pytest.mark.slow
async def test_a_background_round_does_not_block_the_event_loop() -> None:
    """While a round trains in the worker process, a ticker on the event loop keeps ticking
    and the robot's loop would keep the last model; the new one comes at a later BP."""
    data = chapter_graph().walk(60, np.random.default_rng(1), noise_s=0.03, noise_d=0.02)
    config = replace(SMALL, first_at=60, first_iterations=300)
    learner = Learner(config, background=True)
    ticks = 0

    async def ticker() -> None:
        nonlocal ticks
        while learner.busy:
            ticks += 1
            await asyncio.sleep(0.002)

    try:
        await learner.at_bp(data)  # a round is due at 60 BPs: submitted, not awaited
        assert learner.ensemble is None and learner.busy
        await ticker()
        assert ticks >= 5  # a blocking round would have finished before the first tick
        await learner.at_bp(data)
        assert learner.ensemble is not None and learner.rounds[0].started_at == 60
    finally:
        learner.close()
    # and lock-step: the same round, run at its BP before returning
    lock = Learner(config)
    await lock.at_bp(data)
    assert lock.ensemble is not None


def test_coverage_condition_holds_the_rule_until_met_situations_are_covered() -> None:
    rule = StoppingRule(window=10, max_bps=500, cover_seen=2, cover_tries=2)
    curve = curve_of(resolved(60))
    assert rule.check(curve, {("a",): [2, 3], ("b",): [1, 0]}) == "rule"  # b seen once
    assert rule.check(curve, {("a",): [2, 3], ("b",): [1, 1]}) is None  # b: 1 < 2 tries
    assert rule.check(curve, {("a",): [2, 3], ("b",): [2, 2]}) == "rule"
    with pytest.raises(ValueError, match="tries"):
        rule.check(curve)
    assert StoppingRule(window=10).check(curve) == "rule"  # off by default: no tries needed


def test_situation_tries_counts_every_recorded_decision() -> None:
    from controller.efsm.explore.policies import situation_tries

    rows = _rows([(RED_O, 1), (GREEN_R, 0), (RED_O, 1), (GREEN_R, 1)])
    assert situation_tries(SCHEME, rows, 1) == {("Ro",): [0, 2], ("G",): [1, 1]}
    assert situation_tries(SCHEME, rows, 2) == {("Ro",): [0, 1], ("Ro", 1, "G"): [1, 1],
                                                ("G", 0, "Ro"): [0, 1]}
