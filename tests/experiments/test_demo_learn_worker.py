"""The demo's learning side gives the same data and weights in a worker process as in this one:
what lets `khepera demo` run it beside the test side without changing a number."""

from __future__ import annotations

import asyncio
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest
import torch

from controller.efsm.data.dataset import load_dataset
from controller.efsm.models.modelfile import load_model
from controller.experiments.demo_learn import (
    Explored,
    explore_clean,
    explore_in_worker,
)

# 21 BPs: past the first on-line round (at 20), so the on-line training takes part.
BPS = 21


@pytest.mark.slow
@pytest.mark.timeout(600)
async def test_worker_learning_is_the_same_as_in_process(tmp_path: Path) -> None:
    (tmp_path / "here").mkdir()
    (tmp_path / "there").mkdir()
    here = await explore_clean(tmp_path / "here", 3, BPS, BPS, None)
    pool = ProcessPoolExecutor(1, multiprocessing.get_context("spawn"))
    loop = asyncio.get_running_loop()
    try:
        there: Explored = await loop.run_in_executor(
            pool, explore_in_worker, tmp_path / "there", 3, BPS, BPS)
    finally:
        pool.shutdown()
    assert len(here.clean) == len(there.clean) > 0
    assert here.clean.points == there.clean.points
    assert here.before == there.before == BPS
    assert here.exploration["control_steps"] == there.exploration["control_steps"] > 0
    assert here.exploration["training_rounds"] == there.exploration["training_rounds"] == 2
    assert here.trained.train_mse == there.trained.train_mse
    mine, theirs = here.trained.model.state_dict(), there.trained.model.state_dict()
    assert mine.keys() == theirs.keys()
    for name, value in mine.items():
        assert torch.equal(value, theirs[name]), name
    # the worker wrote its report files where it was told, the same data as returned
    assert load_dataset(tmp_path / "there" / "dataset_clean.json").points == there.clean.points
    # model.pt is the on-line model, as returned
    saved, _, info = load_model(tmp_path / "there" / "model.pt")
    for name, value in saved.state_dict().items():
        assert torch.equal(value, theirs[name]), name
    assert info["online"] == 1 and info["train_mse"] == there.trained.train_mse
