"""The Elman network's output heads: the symbol head's exact gradients, its predictions always
naming a symbol, the two heads on an outcome that history cannot settle, and the model file."""

from pathlib import Path

import numpy as np
import pytest
import torch

from controller.efsm.data.dataset import save_dataset
from controller.efsm.data.symbols import UNCLEAR, SymbolScheme
from controller.efsm.models.elman import ElmanConfig, ElmanNet
from controller.efsm.models.ensemble import StackTrainer, init_stack, loss_and_grads
from controller.efsm.models.forecaster import rollout_programs
from controller.efsm.models.heads import D_WEIGHT, SymbolHead, make_head
from controller.efsm.models.modelfile import load_model, save_model
from controller.efsm.models.train import TrainConfig, make_model, train
from controller.efsm.truth.graph import chapter_graph
from controller.experiments.efsm import train_run
from controller.experiments.errors import InputError
from tests.efsm.helpers import assert_matches_autograd, plain_forward

DATA = chapter_graph().walk(40, np.random.default_rng(5), noise_s=0.03, noise_d=0.02)
SCHEME = SymbolScheme()


def test_symbol_head_gradients_match_autograd() -> None:
    rng = np.random.default_rng(1)
    config = ElmanConfig(3, 6, head="symbols")
    p = init_stack(config, [1, 2])
    assert p.v.shape == (2, 7, 6)  # six symbol logits and d
    x = rng.random((2, 5, 4, 5))
    y = np.concatenate([SymbolHead(3).vectors[rng.integers(0, 6, (5, 4))],
                        rng.random((5, 4, 1))], axis=-1)
    y[..., :3] += rng.normal(0, 0.03, (5, 4, 3))  # measured, not clean
    loss, grads = loss_and_grads(p, x, y)
    params, z = plain_forward(p, x)  # (K, L, B, 7)
    target = torch.tensor(SymbolHead(3).symbol_index(y[..., :3]))
    ce = torch.nn.functional.cross_entropy(
        z[..., :6].reshape(-1, 6), target.expand(2, 5, 4).reshape(-1), reduction="none")
    d_err = torch.sigmoid(z[..., 6]) - torch.tensor(y[..., 3])
    ref = ce.reshape(2, -1).mean(dim=1) + D_WEIGHT * (d_err ** 2).reshape(2, -1).mean(dim=1)
    assert_matches_autograd(loss, grads, ref, params)


def test_nearest_symbol_and_outputs_name_a_symbol() -> None:
    head = SymbolHead(3, observed=0.4, reached=0.9)
    assert [SCHEME.short(i, r) for i in range(3) for r in (False, True)] == \
        ["Ro", "R", "Go", "G", "Bo", "B"]
    s = np.array([[0.45, 0.0, 0.02], [0.0, 0.8, 0.1], [0.0, 0.1, 0.5]])
    assert head.symbol_index(s).tolist() == [0, 3, 4]
    z = np.random.default_rng(2).normal(0, 3, (50, 7))
    out = head.outputs(z)
    assert out.shape == (50, 4)
    np.testing.assert_array_equal(out[:, :3], head.vectors[np.argmax(z[:, :6], axis=1)])
    scheme = SymbolScheme(observed=0.4, reached=0.9)
    assert scheme.clear(out[:, :3]).all()
    assert ((out[:, 3] > 0) & (out[:, 3] < 1)).all()


def test_an_unsettled_outcome_is_a_mean_for_the_sigmoid_head_and_the_likelier_symbol_for_the_symbols_head() -> None:  # noqa: E501
    """One input, two outcomes: "red observed" 60 % and "green observed" 40 % of the time,
    independently of everything before. The squared error's optimum is their mean, which
    names no symbol; the cross-entropy's picks red, right 60 % of the time."""
    rng = np.random.default_rng(0)
    n = 400
    red = rng.random(n) < 0.6
    s = np.where(red[:, None], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0])
    x = np.concatenate([s, np.full((n, 1), 0.3), np.zeros((n, 1))], axis=1)
    xw, yw = x[:-1][None], x[1:, :4][None]  # windows of one BP from the blank context
    answers = {}
    for head in ("sigmoid", "symbols"):
        trainer = StackTrainer(init_stack(ElmanConfig(3, 4, head=head), [0]), xw, yw, 600,
                               0.05, np.zeros(5), [np.random.default_rng(0)])
        trainer.run(600)
        net = ElmanNet(ElmanConfig(3, 4, head=head))
        trainer.stack.write_into(net, 0)
        prediction = rollout_programs(net, np.zeros((0, 5)), x[0, :4],
                                      np.zeros((1, 1), dtype=np.int64))[0, 0]
        answers[head] = SCHEME.symbol(prediction[:3])
        if head == "sigmoid":  # the mean of the outcomes seen
            np.testing.assert_allclose(prediction[:2], [red.mean() * 0.5, (1 - red.mean()) * 0.5],
                                       atol=0.03)
    assert answers == {"sigmoid": UNCLEAR, "symbols": "Ro"}


def test_the_model_file_keeps_the_head_and_reads_files_from_before_it(tmp_path: Path) -> None:
    model = make_model("elman", 3, 6, seed=0, head="symbols", levels=(0.4, 0.9))
    fit = train(model, DATA, TrainConfig(iterations=30, members=2, keep=1))
    assert fit.mse > 0
    path = tmp_path / "m.pt"
    save_model(model, path, DATA)
    again, _, _ = load_model(path)
    assert isinstance(again, ElmanNet)
    assert again.config == model.config
    assert again.head == make_head("symbols", 3, (0.4, 0.9))
    x = torch.as_tensor(DATA.inputs())
    torch.testing.assert_close(again.sequence(x), model.sequence(x))
    old = make_model("elman", 3, 6, seed=0)  # a file written before the heads
    blob_path = tmp_path / "old.pt"
    save_model(old, blob_path, DATA)
    blob = torch.load(blob_path, weights_only=True)
    del blob["config"]["head"], blob["config"]["levels"]
    torch.save(blob, blob_path)
    loaded, _, _ = load_model(blob_path)
    assert isinstance(loaded, ElmanNet) and loaded.config.head == "sigmoid"
    torch.testing.assert_close(loaded.sequence(x), old.sequence(x))


def test_train_run_names_a_bad_head(tmp_path: Path) -> None:
    data = tmp_path / "d.json"
    save_dataset(DATA, data)
    with pytest.raises(InputError, match="--head 'softmax'"):
        train_run(data, tmp_path / "m.pt", 10, head="softmax")
    with pytest.raises(InputError, match="GRU: sigmoid only"):
        train_run(data, tmp_path / "m.pt", 10, kind="gru", head="symbols")
    with pytest.raises(ValueError, match="output head 'x'"):
        ElmanConfig(3, 4, head="x")  # type: ignore[arg-type]


def test_the_cli_trains_either_head_and_says_what_is_wrong(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from controller.cli import app

    data = tmp_path / "d.json"
    save_dataset(DATA, data)
    cli = CliRunner()
    for head in ("symbols", "sigmoid"):
        out = tmp_path / f"{head}.pt"
        result = cli.invoke(app, ["efsm", "train", "--data", str(data), "--iterations", "20",
                                  "--members", "1", "--head", head, "--out", str(out)])
        assert result.exit_code == 0, result.output
        model, _, _ = load_model(out)
        assert isinstance(model, ElmanNet) and model.config.head == head
    result = cli.invoke(app, ["efsm", "train", "--data", str(data), "--head", "softmax",
                              "--out", str(tmp_path / "x.pt")])
    assert result.exit_code != 0
    assert "--head 'softmax'" in result.output
    assert not (tmp_path / "x.pt").exists()
