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
from controller.experiments.demo_learn import (
    Explored,
    Trained,
    explore_clean,
    explore_in_worker,
    train_final,
    train_in_worker,
)

# 21 BPs: past the first on-line round (at 20), so the on-line training takes part.
BPS, ITERS = 21, 40


@pytest.mark.slow
@pytest.mark.timeout(600)
async def test_worker_learning_is_the_same_as_in_process(tmp_path: Path) -> None:
    (tmp_path / "here").mkdir()
    (tmp_path / "there").mkdir()
    here = await explore_clean(tmp_path / "here", 3, BPS, BPS, None)
    here_fit = train_final(tmp_path / "here", here.clean, 3, ITERS, progress=False)
    pool = ProcessPoolExecutor(1, multiprocessing.get_context("spawn"))
    loop = asyncio.get_running_loop()
    try:
        there: Explored = await loop.run_in_executor(
            pool, explore_in_worker, tmp_path / "there", 3, BPS, BPS)
        there_fit: Trained = await loop.run_in_executor(
            pool, train_in_worker, tmp_path / "there", there.clean, 3, ITERS)
    finally:
        pool.shutdown()
    assert len(here.clean) == len(there.clean) > 0
    assert here.clean.points == there.clean.points
    assert here.before == there.before == BPS
    assert here.exploration["control_steps"] == there.exploration["control_steps"] > 0
    assert here_fit.train_mse == there_fit.train_mse
    mine, theirs = here_fit.model.state_dict(), there_fit.model.state_dict()
    assert mine.keys() == theirs.keys()
    for name, value in mine.items():
        assert torch.equal(value, theirs[name]), name
    # the worker wrote its report files where it was told, the same data as returned
    assert load_dataset(tmp_path / "there" / "dataset_clean.json").points == there.clean.points
    assert (tmp_path / "there" / "model.pt").stat().st_size > 0
