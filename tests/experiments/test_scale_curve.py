"""`bench/scale_curve.py`'s learning curve on the smallest generated arena with tiny budgets:
one exploration cut at each prefix length, a model trained on exactly that prefix, every
model scored on the same held-out run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from controller.efsm.data.dataset import load_dataset
from controller.efsm.models.modelfile import load_model
from controller.experiments.scale import MODELS, ScaleSize
from controller.experiments.scale_curve import learning_curve

BUDGET, PREFIXES, HORIZON = 24, (12, 24), 3
SIZE = ScaleSize(iterations=60, members=2, gru_iterations=30, test_bps=14, horizon=HORIZON,
                 hidden=5)


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_one_exploration_cut_at_each_prefix(tmp_path: Path) -> None:
    lines = list(learning_curve(3, 3, 1, BUDGET, PREFIXES, tmp_path, SIZE))
    assert json.loads(json.dumps(lines)) == lines
    assert [line["bps"] for line in lines] == list(PREFIXES)
    assert all(line["explored"] == BUDGET and line["budget"] == BUDGET for line in lines)
    full = load_dataset(tmp_path / f"dataset-n3-k3-s1-b{BUDGET}.json")
    assert len(full) == BUDGET and full.meta.stopped_by == "budget"
    for line, n in zip(lines, PREFIXES, strict=True):
        stem = f"dataset-n3-k3-s1-b{BUDGET}-p{n}"
        prefix = load_dataset(tmp_path / f"{stem}.json")
        assert prefix.points == full.points[:n]
        _, trained_on, _ = load_model(tmp_path / f"{stem}.pt")
        # the training data are the prefix's (re-observations dropped), never a later BP
        assert 2 <= len(trained_on) <= n
        assert set(line["accuracy"]) == set(MODELS)
        for scores in line["accuracy"].values():
            assert sorted(scores, key=int) == [str(h) for h in range(1, HORIZON + 1)]
            assert all(0.0 <= v["lo"] <= v["mean"] <= v["hi"] <= 1.0 for v in scores.values())
    # the same held-out run for every prefix
    assert lines[0]["test_graph_states"] == lines[1]["test_graph_states"] > 0


def test_bad_prefixes_are_refused_before_anything_runs(tmp_path: Path) -> None:
    for prefixes in ([1], [BUDGET + 1], []):
        with pytest.raises(ValueError, match="prefix lengths"):
            learning_curve(3, 3, 1, BUDGET, prefixes, tmp_path / "out", SIZE)
    assert not (tmp_path / "out").exists()
