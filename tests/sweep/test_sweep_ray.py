"""Sweeps on a local Ray (one per module: Ray takes seconds to start): a rerun submits only the
runs that are missing, whether the first run was interrupted, failed in places or lost files;
and the real `rl` run is the learned policy's numbers of `khepera rl train` + `rl evaluate`."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from controller.experiments.sweep import make_spec, run_key, run_sweep
from protocol.errors import KheperaError

ray = pytest.importorskip("ray", reason="the sweep extra (ray) is not installed")


@pytest.fixture(scope="module", autouse=True)
def local_ray() -> Iterator[None]:
    # The fake runners below live in this module, which Ray's workers cannot import by name.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    yield
    ray.shutdown()


def score(kind: str, params: dict[str, Any], seed: int) -> dict[str, float | None]:
    return {"score": 10 * params["epsilon"] + seed}


def fails_on_seed_1(kind: str, params: dict[str, Any], seed: int) -> dict[str, float | None]:
    if seed == 1:
        raise KheperaError("robot lost")
    return score(kind, params, seed)


SPEC = make_spec("rl", ["epsilon=0.1,0.2", "p1=1,2"], "0-2")  # 4 cells × 3 seeds


def keys(spec: Any) -> set[str]:
    return {run_key(spec.kind, spec.params(c), s) for c in spec.cells() for s in spec.seeds}


def test_rerun_after_an_interrupt_runs_only_the_missing(tmp_path: Path) -> None:
    def interrupt(done: int, total: int, what: str) -> None:
        if done == 5:  # Ctrl-C in the driver after the 5th run has been written
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(SPEC, tmp_path, progress=interrupt, runner=score)
    kept = {p.stem for p in (tmp_path / "runs").glob("*.json")}
    assert len(kept) == 5
    again = run_sweep(SPEC, tmp_path, runner=score)
    assert again.skipped == 5 and set(again.submitted) == keys(SPEC) - kept
    assert not again.failed
    cells = again.table["cells"]
    assert [c["runs"] for c in cells] == [3, 3, 3, 3]
    # score = 10 ε + seed over seeds 0..2: mean 10 ε + 1 in every cell
    assert [c["metrics"]["score"]["mean"] for c in cells] == pytest.approx([2, 2, 3, 3])
    assert again.table["figures"] == ["sweep_score.png"]  # a 2-D grid: one heat map
    assert (tmp_path / "sweep_score.png").stat().st_size > 0
    third = run_sweep(SPEC, tmp_path, runner=score)  # all finished: Ray is not even asked
    assert third.submitted == [] and third.skipped == 12


def test_failed_and_lost_runs_are_the_only_ones_rerun(tmp_path: Path) -> None:
    first = run_sweep(SPEC, tmp_path, runner=fails_on_seed_1)
    assert len(first.failed) == 4 and all("robot lost" in f for f in first.failed)
    assert first.table["runs"] == {"finished": 8, "total": 12}
    lost = sorted((tmp_path / "runs").glob("*.json"))[:2]
    for path in lost:
        path.unlink()
    (tmp_path / "runs" / "stray.json").write_text('{"format": "khepera-sweep-run"')
    again = run_sweep(SPEC, tmp_path, runner=score)
    seed_1 = {run_key("rl", SPEC.params(c), 1) for c in SPEC.cells()}
    assert set(again.submitted) == seed_1 | {p.stem for p in lost}
    assert again.table["runs"]["finished"] == 12


def test_cli_real_rl_runs_match_rl_train_and_evaluate(tmp_path: Path) -> None:
    from controller.cli import app

    args = ["sweep", "rl", "--grid", "epsilon=0.05,0.2", "--seeds", "0-1", "--steps", "60",
            "--set", "eval_steps=40", "--set", "eval_seeds=1", "--out", str(tmp_path / "s")]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "4/4 runs finished" in result.stdout
    assert (tmp_path / "s" / "results.csv").read_text().startswith("epsilon,runs,")
    assert (tmp_path / "s" / "sweep_collisions_per_1000.png").is_file()
    table = json.loads((tmp_path / "s" / "results.json").read_text())
    assert table["cells"][1]["metrics"]["forward_per_step"]["n"] == 2  # ε = 0.2, seeds 0, 1
    records = [json.loads(p.read_text()) for p in (tmp_path / "s" / "runs").glob("*.json")]
    run = next(r for r in records if r["seed"] == 1 and r["cell"] == {"epsilon": 0.2})

    from controller.experiments.rl import parse_settings, rl_evaluate, rl_train
    from controller.signals import run as run_async
    model = tmp_path / "m.npz"
    run_async(rl_train(model, "e2", 60, 1, parse_settings(["epsilon=0.2"], 0.3)))
    report = run_async(rl_evaluate(model, 40, 1, sim="e2"))
    learned = report["policies"]["learned"]
    for name in ("collisions_per_1000", "forward_per_step", "near_red_fraction"):
        assert run["metrics"][name] == pytest.approx(learned[name]["mean"]), name
