"""The chapter regime, one switch each: training (plain batch gradient descent on the whole
sequence, 5,000 iterations) and exploration (refractory off, so preprocessing removes the
re-observations the chapter's did)."""

import asyncio
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from controller.cli import app
from controller.efsm.data.dataset import load_dataset
from controller.efsm.data.preprocess import drop_reobservations
from controller.efsm.models.ensemble import ElmanStack, loss_and_grads, member_seed
from controller.efsm.models.modelfile import load_model
from controller.efsm.models.train import (
    CHAPTER_ITERATIONS,
    CHAPTER_LEARNING_RATE,
    CHAPTER_RESTARTS,
    TrainConfig,
    chapter_config,
    make_model,
    train,
)
from controller.efsm.truth.graph import chapter_graph
from controller.experiments.chapter import chapter_explore_run


def _data(n: int = 30):  # type: ignore[no-untyped-def]
    return chapter_graph().walk(n, np.random.default_rng(3), noise_s=0.03)


def test_chapter_config_is_one_network_plain_gd_on_the_whole_sequence() -> None:
    c = chapter_config(seed=4)
    assert (c.regime, c.iterations, c.window, c.input_noise, c.members, c.keep) == \
        ("chapter", CHAPTER_ITERATIONS, None, 0.0, CHAPTER_RESTARTS, 1)
    assert CHAPTER_ITERATIONS == 5000
    assert TrainConfig().regime == "default" and TrainConfig().window is not None
    with pytest.raises(ValueError, match="regime"):
        TrainConfig(regime="tani")  # type: ignore[arg-type]


def test_chapter_regime_steps_are_plain_gradient_descent_over_the_full_sequence() -> None:
    data = _data()
    model = make_model("elman", 3, 8, 0)
    before = ElmanStack.from_nets([model])
    x, y = data.training_pairs()
    # the expected step: the gradient of the MSE of the one unbroken sequence (T, 1 window)
    _, grads = loss_and_grads(before, x[None, :, None, :], y[:, None, :])
    fit = train(model, data, chapter_config(seed=0, iterations=1, restarts=1))
    after = ElmanStack.from_nets([model])
    for name, w0, g, w1 in zip(ElmanStack.NAMES, before.arrays(), grads, after.arrays(),
                               strict=True):
        np.testing.assert_allclose(w1, w0 - CHAPTER_LEARNING_RATE * g, atol=1e-12,
                                   err_msg=name)
    assert fit.optimiser == "gd" and fit.member_seeds == [0]
    # the default regime's first step is another one (Adam on windows, with noise)
    other = make_model("elman", 3, 8, 0)
    train(other, data, TrainConfig(iterations=1, members=1, keep=1))
    assert not torch.allclose(other.w, model.w)


def test_chapter_restarts_descend_alone_and_the_lowest_training_mse_is_kept() -> None:
    data = _data()
    x, y = data.training_pairs()
    alone = []  # each initialisation trained by itself, as the one-network regime does
    for k in range(3):
        net = make_model("elman", 3, 8, member_seed(4, k))
        train(net, data, chapter_config(seed=member_seed(4, k), iterations=40, restarts=1))
        loss, _ = loss_and_grads(ElmanStack.from_nets([net]), x[None, :, None, :],
                                 y[:, None, :])
        alone.append((float(loss[0]), net))
    best = min(range(3), key=lambda k: alone[k][0])
    # not a tie, and not the first initialisation (a rule that kept member 0 would fail)
    assert len({round(v, 6) for v, _ in alone}) == 3 and best != 0
    model = make_model("elman", 3, 8, 4)
    fit = train(model, data, chapter_config(seed=4, iterations=40, restarts=3))
    assert fit.selected == best and fit.member_seeds == [member_seed(4, k) for k in range(3)]
    for w, w_alone in zip(ElmanStack.from_nets([model]).arrays(),
                          ElmanStack.from_nets([alone[best][1]]).arrays(), strict=True):
        np.testing.assert_allclose(w, w_alone, atol=1e-10)


def test_train_cli_regime_chapter_records_it(tmp_path: Path) -> None:
    from controller.efsm.data.dataset import save_dataset

    save_dataset(_data(), tmp_path / "d.json")
    result = CliRunner().invoke(app, ["efsm", "train", "--data", str(tmp_path / "d.json"),
                                      "--out", str(tmp_path / "m.pt"), "--iterations", "50",
                                      "--regime", "chapter"])
    assert result.exit_code == 0, result.output
    _, _, info = load_model(tmp_path / "m.pt")
    assert info["chapter_regime"] == 1 and info["members"] == CHAPTER_RESTARTS
    bad = CliRunner().invoke(app, ["efsm", "train", "--data", str(tmp_path / "d.json"),
                                   "--out", str(tmp_path / "m2.pt"), "--regime", "tani"])
    assert bad.exit_code == 2 and "--regime" in bad.output


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_refractory_off_leaves_the_reobservations_to_preprocessing(tmp_path: Path) -> None:
    # chapter arena, seed 1: the robot sees red again right after its first sighting, and
    # once more within 16 BPs
    asyncio.run(chapter_explore_run(tmp_path / "off.json", 1, "chapter", branching_points=16))
    off = load_dataset(tmp_path / "off.json")
    assert len(off) == 16 and off.meta.notes["refractory_mm"] == 0.0
    _, report_off = drop_reobservations(off)
    result = CliRunner().invoke(app, ["efsm", "explore", "--arena", "chapter", "--seed", "1",
                                      "--branching-points", "16", "--policy", "random",
                                      "--out", str(tmp_path / "on.json")])
    assert result.exit_code == 0, result.output
    _, report_on = drop_reobservations(load_dataset(tmp_path / "on.json"))
    assert len(report_off.dropped) >= 2
    assert len(report_off.dropped) > len(report_on.dropped)
