"""Ten landmarks of ten colours end to end (`bench/scale.py`'s N = 10, K = 10 line) with tiny
budgets: the generated arena validates, the camera tells its ten colours apart, exploration
records ten channels and branching points of several colours, and the Elman network, the
baselines and the planner run on it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from controller.efsm.data.dataset import load_dataset
from controller.efsm.data.symbols import UNCLEAR, SymbolScheme
from controller.experiments.efsm import landmarks
from controller.experiments.rigs import arena_features
from controller.experiments.scale import MODELS, ScaleSize, run_scale
from controller.features import PALETTE_CONFIG, FeatureConfig
from protocol.palette import PALETTE, PALETTE_NAMES
from sim_backend.arena import load_arena
from sim_backend.generate import generate_arena

BPS, HORIZON = 30, 3
SIZE = ScaleSize(bps=BPS, iterations=200, members=2, gru_iterations=30, test_bps=14,
                 horizon=HORIZON, goals=10, plan_horizon=3, plan_budget=4, hidden=16)


def test_the_camera_colours_of_an_arena() -> None:
    ten = generate_arena(10, 10, seed=1000)
    assert arena_features(ten) == PALETTE_CONFIG
    assert sorted(c for _, c in landmarks(ten)) == sorted(PALETTE_NAMES)
    four = generate_arena(6, 4, seed=2)
    assert arena_features(four).colours == ("red", "yellow", "green", "blue")  # hue order
    # up to three colours, and every shipped arena: the default, as before the palette
    assert arena_features(generate_arena(5, 3, seed=2)) == FeatureConfig()
    assert arena_features(generate_arena(5, 2, seed=2)) == FeatureConfig()
    for name in ("efsm", "chapter", "default", "e1", "e2"):
        assert arena_features(load_arena(name)) == FeatureConfig()


@pytest.fixture(scope="module")
def line(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("scale-k10")
    lines = list(run_scale([(10, 10, 600)], 1, out, SIZE))
    assert len(lines) == 1
    return lines[0]


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_ten_colours_end_to_end(line: dict[str, Any]) -> None:
    assert json.loads(json.dumps(line)) == line
    assert (line["N"], line["K"]) == (10, 10)
    arena = load_arena(line["arena"])
    assert {o.name.split()[1] for o in arena.objects} == set(PALETTE_NAMES)
    # validated: an observed and a reached state of each of the ten landmarks
    assert line["true_graph"]["states"] >= 20
    data = load_dataset(Path(line["arena"]).parent / "dataset-n10-k10-s1.json")
    assert data.meta.channels == tuple(c.name for c in PALETTE) and data.n_s == 10
    assert len(data) == BPS
    scheme = SymbolScheme.from_meta(data.meta)
    symbols = [scheme.symbol(p.s) for p in data.points]
    named = {s.rstrip("o") for s in symbols if s != UNCLEAR}
    assert len(named) >= 4, symbols  # branching points at landmarks of several colours
    assert set(line["accuracy"]) == set(MODELS)
    for name, acc in line["accuracy"].items():
        assert list(acc) == [str(h) for h in range(1, HORIZON + 1)], name
        for h, v in acc.items():
            assert 0.0 <= v["lo"] <= v["mean"] <= v["hi"] <= 1.0, (name, h, v)
    plan = line["planning"]
    # goals are the reached symbols of the colours the held-out run's true graph holds
    assert len(plan["goals"]) >= 4 and all(g[0] in "ROYLGCABVM" for g in plan["goals"])
    assert plan["cases"] >= 1 and 0.0 <= plan["success_rate"] <= 1.0
