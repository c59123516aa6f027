from pathlib import Path

import numpy as np
import pytest
import torch

from controller.efsm.data.dataset import DatasetMeta
from controller.efsm.evaluation.report import fit_baselines
from controller.efsm.models.elman import _tanh_recurrence
from controller.efsm.models.forecaster import all_programs, rollout_programs
from controller.efsm.models.modelfile import ModelFileError, load_model, save_model
from controller.efsm.models.train import make_model, matched_gru_hidden
from controller.efsm.truth.graph import chapter_graph

HISTORY = chapter_graph().walk(9, np.random.default_rng(5), noise_s=0.05).inputs()
CURRENT = np.array([0.5, 0.02, 0.0, 0.3])


def test_all_programs_binary_order() -> None:
    p = all_programs(5)
    assert p.shape == (32, 5)
    assert p[0].tolist() == [0, 0, 0, 0, 0] and p[1].tolist() == [0, 0, 0, 0, 1]
    assert p[-1].tolist() == [1] * 5 and len({tuple(r) for r in p}) == 32


def test_numpy_recurrence_matches_torch() -> None:
    gen = torch.Generator().manual_seed(0)
    pre = torch.randn(6, 3, 4, generator=gen, dtype=torch.float64)
    u = 0.5 * torch.randn(4, 4, generator=gen, dtype=torch.float64)
    h0 = torch.randn(3, 4, generator=gen, dtype=torch.float64)

    def reference(pre: torch.Tensor, u: torch.Tensor, h0: torch.Tensor) -> torch.Tensor:
        h, out = h0, []
        for t in range(pre.shape[0]):
            h = torch.tanh(pre[t] + h @ u)
            out.append(h)
        return torch.stack(out)

    torch.testing.assert_close(_tanh_recurrence(pre, u, h0), reference(pre, u, h0))


@pytest.mark.parametrize("kind", ["elman", "gru"])
def test_batched_prediction_equals_step_by_step(kind: str) -> None:
    model = make_model(kind, 3, 6, seed=3)
    programs = all_programs(5)
    batched = rollout_programs(model, HISTORY, CURRENT, programs)
    for i, prog in enumerate(programs):
        roll = model.start(HISTORY, CURRENT)
        for j, a in enumerate(prog):
            np.testing.assert_allclose(roll.step(np.array([a])), batched[i, j][None],
                                       rtol=0, atol=1e-12)
    # different programs really give different predictions (the decision matters)
    assert np.abs(batched[0] - batched[-1]).max() > 1e-3


@pytest.mark.parametrize("kind", ["elman", "gru"])
def test_closed_loop_equals_teacher_forcing_on_its_own_predictions(kind: str) -> None:
    model = make_model(kind, 3, 6, seed=4)
    prog = np.array([1, 0, 1, 1])
    pred = rollout_programs(model, HISTORY, CURRENT, prog[None])[0]
    feed = np.vstack([CURRENT, pred[:-1]])
    inputs = np.vstack([HISTORY, np.hstack([feed, prog[:, None]])])
    with torch.no_grad():
        forced = model.sequence(torch.as_tensor(inputs)).numpy()
    np.testing.assert_allclose(forced[len(HISTORY):], pred, atol=1e-12)


def test_save_load_roundtrip_and_errors(tmp_path: Path) -> None:
    model = make_model("elman", 3, 7, seed=1)
    path = tmp_path / "m.pt"
    data = chapter_graph().walk(10, np.random.default_rng(0))
    data = type(data)(meta=DatasetMeta(source="test", d_max_mm=1234.0), points=data.points)
    save_model(model, path, data, {"train_mse": 0.5})
    loaded, data2, info = load_model(path)
    assert data2 == data and data2.meta.d_max_mm == 1234.0 and info == {"train_mse": 0.5}
    assert loaded.config == model.config
    programs = all_programs(3)
    np.testing.assert_array_equal(rollout_programs(loaded, HISTORY, CURRENT, programs),
                                  rollout_programs(model, HISTORY, CURRENT, programs))
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ModelFileError, match="not a readable model"):
        load_model(path)
    torch.save({"format": "khepera-efsm-model", "version": 7}, path)
    with pytest.raises(ModelFileError, match="version 7"):
        load_model(path)
    with pytest.raises(ModelFileError, match="no such"):
        load_model(tmp_path / "none.pt")


def test_elman_sequence_records_no_gradients() -> None:
    """The Elman network trains in NumPy (ensemble.py); a torch backward() through its
    NumPy recurrence would miss W, b and U, so it must fail instead."""
    model = make_model("elman", 3, 6, seed=3)
    out = model.sequence(torch.as_tensor(HISTORY))
    assert not out.requires_grad
    with pytest.raises(RuntimeError):
        out.sum().backward()  # type: ignore[no-untyped-call]


def _weights(kind: str, n_s: int, hidden: int) -> int:
    return sum(p.numel() for p in make_model(kind, n_s, hidden, 0).parameters())


@pytest.mark.parametrize(("n_s", "elman_hidden"), [(3, 8), (3, 32), (10, 32)])
def test_the_gru_baseline_has_the_elman_networks_capacity(n_s: int, elman_hidden: int) -> None:
    """Same width would give a GRU three gates' weights; the baseline matches weight counts."""
    h = matched_gru_hidden(n_s, elman_hidden)
    target = _weights("elman", n_s, elman_hidden)
    for other in (h - 1, h + 1):
        assert abs(_weights("gru", n_s, h) - target) <= abs(_weights("gru", n_s, other) - target)
    assert abs(_weights("gru", n_s, h) - target) <= 0.1 * target
    if elman_hidden == 8 and n_s == 3:
        assert h == 4  # the chapter-sized pair the demo has always used (152 against 148)


def test_fit_baselines_sizes_the_gru_after_the_network_it_is_set_beside() -> None:
    data = chapter_graph().walk(40, np.random.default_rng(1), noise_s=0.05)
    small = fit_baselines(data, 8, gru_iterations=2)
    large = fit_baselines(data, 32, gru_iterations=2)
    assert small.gru.config.hidden == 4
    assert large.gru.config.hidden == matched_gru_hidden(data.n_s, 32) > 4
