"""The Elman ensemble: exact gradients, members independent of each other, selection by the
closed-loop loss, reproducible from the seed."""

import numpy as np
import pytest
import torch

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.models.elman import ElmanConfig, ElmanNet
from controller.efsm.models.ensemble import (
    Adam,
    ElmanStack,
    StackTrainer,
    closed_loop_loss,
    init_stack,
    loss_and_grads,
    member_seed,
    unclear_rate,
)
from controller.efsm.models.forecaster import all_programs, rollout_programs
from controller.efsm.models.train import TrainConfig, make_model, train, windows
from controller.efsm.truth.graph import chapter_graph
from tests.efsm.helpers import assert_matches_autograd, plain_forward

DATA = chapter_graph().walk(30, np.random.default_rng(3), noise_s=0.03, noise_d=0.02)


def _windows() -> tuple[np.ndarray, np.ndarray]:
    x, y = DATA.training_pairs()
    xw, yw = windows(torch.as_tensor(x), torch.as_tensor(y), 8)
    return xw.numpy(), yw.numpy()


def _noise() -> np.ndarray:
    return np.array([0.1, 0.1, 0.1, 0.1, 0.0])


def test_gradients_match_autograd() -> None:
    rng = np.random.default_rng(0)
    p = init_stack(ElmanConfig(3, 6), [1, 2, 3])
    x = rng.random((3, 7, 5, 5))
    x[..., -1] = rng.integers(0, 2, (3, 7, 5))
    y = rng.random((7, 5, 4))
    loss, grads = loss_and_grads(p, x, y)
    params, z = plain_forward(p, x)
    ref = ((torch.sigmoid(z) - torch.tensor(y)[None]) ** 2).mean(dim=(1, 2, 3))
    assert_matches_autograd(loss, grads, ref, params)


def test_each_member_trains_as_if_alone() -> None:
    """Five members (more than one NumPy chunk), some dropped half-way: every survivor ends
    exactly where the same network trained alone ends."""
    x, y = _windows()
    seeds = [member_seed(7, k) for k in range(5)]
    trainer = StackTrainer(init_stack(ElmanConfig(3, 8), seeds), x, y, 60, 0.01, _noise(),
                           [np.random.default_rng([7, k]) for k in range(5)])
    assert StackTrainer.CHUNK < 5
    trainer.run(30)
    trainer.keep([1, 4])
    trainer.run(30)
    assert trainer.stack.members == 2
    for j, k in enumerate((1, 4)):
        alone = StackTrainer(init_stack(ElmanConfig(3, 8), [seeds[k]]), x, y, 60, 0.01,
                             _noise(), [np.random.default_rng([7, k])])
        alone.run(60)
        for a, b in zip(trainer.stack.arrays(), alone.stack.arrays(), strict=True):
            np.testing.assert_allclose(a[j], b[0], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="iterations are done"):
        trainer.run(1)


def test_member_seeds_are_distinct_and_member_zero_is_the_model() -> None:
    assert member_seed(5, 0) == 5
    seeds = {member_seed(s, k) for s in range(3) for k in range(8)}
    assert len(seeds) == 24
    net = make_model("elman", 3, 8, seed=5)
    stack = init_stack(ElmanConfig(3, 8), [5])
    np.testing.assert_array_equal(stack.w[0], net.w.detach().numpy())


def test_closed_loop_loss_is_the_free_running_error_along_the_record() -> None:
    p = init_stack(ElmanConfig(3, 5), [11, 12])
    x = DATA.inputs()
    got = closed_loop_loss(p, x, horizon=3, warmup=2)
    for k in range(2):
        net = ElmanNet(ElmanConfig(3, 5))
        p.write_into(net, k)
        errs = []
        for t in range(2, len(x) - 3):
            prog = x[t: t + 3, -1].astype(np.int64)[None]
            pred = rollout_programs(net, x[:t], x[t, :4], prog)[0]
            errs.append((pred - x[t + 1: t + 4, :4]) ** 2)
        assert got[k] == pytest.approx(float(np.mean(errs)), rel=1e-10)
    assert got[0] != pytest.approx(got[1])
    with pytest.raises(ValueError, match="no start"):
        closed_loop_loss(p, x[:4], horizon=3)


def test_unclear_rate_counts_unclear_symbols_over_all_programs() -> None:
    scheme = SymbolScheme()
    x = DATA.inputs()
    net = make_model("elman", 3, 8, seed=0)
    train(net, DATA, TrainConfig(iterations=300, members=1, keep=1))
    p = ElmanStack.from_nets([net, ElmanNet(ElmanConfig(3, 8),
                                            torch.Generator().manual_seed(21))])
    got = unclear_rate(p, x, scheme.clear, horizon=4, warmup=2)
    for k in range(2):
        member = ElmanNet(ElmanConfig(3, 8))
        p.write_into(member, k)
        preds = np.stack([rollout_programs(member, x[:t], x[t, :4], all_programs(4))
                          for t in range(2, len(x))])
        assert got[k] == pytest.approx(float((scheme.symbols(preds[..., :3]) == "E").mean()),
                                       abs=1e-12)
    assert got[0] < got[1]  # the trained network names its outputs, the untrained one not


def test_vectorised_clear_agrees_with_symbol() -> None:
    scheme = SymbolScheme()
    rng = np.random.default_rng(0)
    s = rng.random((4000, 3))
    s[:1500] = np.round(s[:1500] * 4) / 4  # ties and values on the tolerance boundaries
    s[1500:2500, :2] *= 0.1
    got = scheme.clear(s.reshape(40, 100, 3))
    assert got.shape == (40, 100)
    np.testing.assert_array_equal(got.ravel(), scheme.symbols(s) != "E")
    assert 0.1 < got.mean() < 0.9


def _rank(fit: object, members: list[int]) -> list[int]:
    """Members best first as train ranks them: fewest unclear outputs, then closed-loop MSE."""
    un, cl = fit.unclear, fit.closed_loop  # type: ignore[attr-defined]
    return sorted(members, key=lambda k: (un[k], cl[k]))


def test_train_keeps_the_best_member_by_its_closed_loop_scores() -> None:
    model = make_model("elman", 3, 8, seed=2)
    cfg = TrainConfig(iterations=200, seed=2, members=4, keep=2, select_at=0.5)
    fit = train(model, DATA, cfg)
    assert len(fit.member_seeds) == 4 and len(fit.closed_loop) == len(fit.unclear) == 4
    assert all(c is not None for c in fit.closed_loop + fit.unclear)
    # two were dropped at iteration 100 (scored then); the model is the better survivor
    assert len(fit.survivors) == 2 and fit.selected == _rank(fit, fit.survivors)[0]
    stack = ElmanStack.from_nets([model])
    assert fit.closed_loop[fit.selected] == pytest.approx(
        closed_loop_loss(stack, DATA.inputs(), 5)[0], rel=1e-12)
    assert fit.unclear[fit.selected] == pytest.approx(
        unclear_rate(stack, DATA.inputs(), SymbolScheme().clear, 5)[0], abs=1e-12)
    # the chosen member is exactly that network trained alone with its seeds
    alone = make_model("elman", 3, 8, seed=fit.member_seeds[fit.selected])
    x, y = _windows()
    trainer = StackTrainer(ElmanStack.from_nets([alone]), x, y, 200, 0.01, _noise(),
                           [np.random.default_rng([2, fit.selected])])
    trainer.run(200)
    np.testing.assert_allclose(trainer.stack.w[0], model.w.detach().numpy(), atol=1e-12)


def test_selection_picks_the_best_score() -> None:
    model = make_model("elman", 3, 8, seed=4)
    fit = train(model, DATA, TrainConfig(iterations=120, seed=4, members=3, keep=3))
    assert fit.survivors == [0, 1, 2] and fit.selected == _rank(fit, [0, 1, 2])[0]
    scores = [(fit.unclear[k], fit.closed_loop[k]) for k in range(3)]
    assert len(set(scores)) == 3  # the members really differ


def test_training_is_reproducible_from_the_seed() -> None:
    def weights(seed: int) -> np.ndarray:
        model = make_model("elman", 3, 8, seed=seed)
        train(model, DATA, TrainConfig(iterations=100, seed=seed, members=3, keep=1,
                                       select_at=0.3))
        return model.w.detach().numpy().copy()

    np.testing.assert_array_equal(weights(1), weights(1))
    assert not np.allclose(weights(1), weights(2))


def test_one_member_is_plain_training() -> None:
    a = make_model("elman", 3, 8, seed=3)
    fit = train(a, DATA, TrainConfig(iterations=100, seed=3, members=1, keep=1))
    assert fit.selected == 0 and fit.member_seeds == [3]
    b = make_model("elman", 3, 8, seed=3)  # member 0 of three, none dropped, chosen or not
    x, y = _windows()
    trainer = StackTrainer(ElmanStack.from_nets([b]), x, y, 100, 0.01, _noise(),
                           [np.random.default_rng([3, 0])])
    trainer.run(100)
    np.testing.assert_allclose(trainer.stack.w[0], a.w.detach().numpy(), atol=1e-12)
    assert fit.mse < 0.1


@pytest.mark.parametrize("bad", [dict(members=0), dict(keep=0), dict(members=2, keep=3),
                                 dict(select_at=1.5), dict(select_horizon=0)])
def test_bad_selection_settings_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="member selection"):
        TrainConfig(**bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("weight_decay", [0.0, 1e-3])
def test_numpy_adam_equals_torch_adam(weight_decay: float) -> None:
    """Same hyper-parameters and gradients, including the trainer's learning-rate drop: the
    NumPy Adam follows torch.optim.Adam step for step."""
    rng = np.random.default_rng(11)
    shapes = [(3, 6, 5), (3, 6), (3, 6, 6)]
    start = [rng.normal(size=s) for s in shapes]
    mine = [a.copy() for a in start]
    theirs = [torch.tensor(a, requires_grad=True) for a in start]
    opt = Adam(mine, 0.01, weight_decay=weight_decay)
    ref = torch.optim.Adam(theirs, lr=0.01, weight_decay=weight_decay)
    for step in range(12):
        if step == 8:
            opt.lr = 0.001
            for group in ref.param_groups:
                group["lr"] = 0.001
        grads = [rng.normal(size=s) * 10.0 ** rng.integers(-4, 2) for s in shapes]
        opt.step(grads)
        for t, g in zip(theirs, grads, strict=True):
            t.grad = torch.tensor(g)
        ref.step()
        for a, t in zip(mine, theirs, strict=True):
            np.testing.assert_allclose(a, t.detach().numpy(), rtol=1e-12, atol=1e-15)
    assert not np.allclose(mine[0], start[0])  # the steps moved the parameters
