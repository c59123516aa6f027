"""Reading a sweep's arguments (every bad one is a `SweepError` naming what was wrong, before any
work) and its table (means and 95 % t-intervals over seeds) — no Ray needed."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from controller.cli import app
from controller.experiments.sweep import SweepError, make_spec, parse_seeds
from controller.experiments.sweep_table import heat_grid, write_table
from protocol.errors import KheperaError


@pytest.mark.parametrize(("grid", "seeds", "named"), [
    (["epsilon_x=0.1,0.2"], "0-2", "unknown key 'epsilon_x'"),
    (["epsilon=0.1,2"], "0-2", "epsilon=2"),  # RLConfig: epsilon <= 1
    (["epsilon=0.1,abc"], "0-2", "epsilon=abc"),
    (["steps=100,0"], "0-2", "steps=0"),
    (["epsilon"], "0-2", "'epsilon': expected KEY=V1,V2"),
    (["epsilon=0.1,,0.2"], "0-2", "empty value"),
    (["epsilon=0.1,0.1"], "0-2", "repeated"),
    (["epsilon=0.1", "epsilon=0.2"], "0-2", "epsilon: given twice"),
    (["p1=2,3"], "0-2", "p1=3"),  # p2 (3) must exceed p1: a whole cell is refused
    (["epsilon=0.1"], "3-1", "'3-1'"),
    (["epsilon=0.1"], "0-x", "'0-x'"),
    (["epsilon=0.1"], "-1", "'-1'"),
    (["epsilon=0.1"], "0-2,2", "given twice"),
])
def test_bad_arguments_name_what_is_wrong(grid: list[str], seeds: str, named: str) -> None:
    with pytest.raises(SweepError) as info:
        make_spec("rl", grid, seeds)
    assert isinstance(info.value, KheperaError)
    assert named in str(info.value) and "\n" not in str(info.value)


def test_grid_values_are_typed_and_cells_are_the_product() -> None:
    spec = make_spec("rl", ["epsilon=0.05,0.1", "collision_sensors=[0,5],[1,2,3,4]"], "0-2,7",
                     ["steps=1000"])
    assert spec.seeds == [0, 1, 2, 7]
    assert spec.grid == {"epsilon": [0.05, 0.1], "collision_sensors": [[0, 5], [1, 2, 3, 4]]}
    assert len(spec.cells()) == 4 and spec.cells()[1] == {"epsilon": 0.05,
                                                          "collision_sensors": [1, 2, 3, 4]}
    assert spec.fixed["steps"] == 1000 and spec.fixed["arena"] == "e2"
    assert parse_seeds("0-9") == list(range(10))
    efsm = make_spec("efsm", ["hidden=4,8", "camera_noise=0,8"], "0")
    assert efsm.fixed["policy"] == "balanced" and len(efsm.cells()) == 4
    with pytest.raises(SweepError, match="policy=greedy"):
        make_spec("efsm", ["policy=random,greedy"], "0")


def test_cli_bad_grid_is_one_error_line_and_exit_2(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["sweep", "rl", "--grid", "nope=1,2", "--out",
                                      str(tmp_path / "s")])
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith("error: --grid nope=1: unknown key 'nope'")
    assert not (tmp_path / "s").exists()


def _record(cell: dict[str, object], seed: int, score: float | None) -> dict[str, object]:
    return {"cell": cell, "seed": seed, "seconds": 1.0,
            "metrics": {"score": score, "other": 1.0}}


def test_table_means_and_t_intervals_on_known_numbers(tmp_path: Path) -> None:
    spec = make_spec("rl", ["epsilon=0.1,0.2,0.3"], "0-2")
    records = [_record({"epsilon": 0.1}, s, v) for s, v in enumerate([1.0, 2.0, 3.0])]
    records += [_record({"epsilon": 0.2}, 0, 5.0), _record({"epsilon": 0.2}, 1, None)]
    table = write_table(tmp_path, spec, records)
    first, second, third = table["cells"]
    # mean 2, sample sd 1, t_{0.975, 2} = 4.303: half-width 4.303 / sqrt(3) = 2.4843
    assert first["metrics"]["score"]["mean"] == pytest.approx(2.0)
    assert first["metrics"]["score"]["ci95"] == pytest.approx([2 - 2.48434, 2 + 2.48434],
                                                              abs=1e-4)
    assert second["runs"] == 2 and second["metrics"]["score"]["n"] == 1  # None not counted
    assert second["metrics"]["score"]["ci95"] == [5.0, 5.0]
    assert third["runs"] == 0 and third["metrics"]["score"]["mean"] is None
    with (tmp_path / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["epsilon"] for r in rows] == ["0.1", "0.2", "0.3"]
    assert math.isclose(float(rows[0]["score_hi"]), 4.48434, abs_tol=1e-4)
    assert rows[1]["score_n"] == "1" and rows[2]["score_mean"] == ""
    assert table["figures"] == ["sweep_score.png", "sweep_other.png"]
    assert (tmp_path / "sweep_score.png").stat().st_size > 0


def test_a_run_from_a_sweep_over_other_keys_counts_in_the_cell_of_its_settings(
        tmp_path: Path) -> None:
    # resuming finds runs by their settings, so the table must place them the same way
    spec = make_spec("efsm", ["hidden=4,8"], "0")
    copied = {"cell": {"branching_points": 100}, "seed": 0, "seconds": 1.0,
              "params": {**spec.params({"hidden": 8})}, "metrics": {"score": 0.5}}
    first, second = write_table(tmp_path, spec, [copied])["cells"]
    assert (first["runs"], second["runs"]) == (0, 1)
    assert second["metrics"]["score"]["mean"] == 0.5


def test_heat_map_puts_each_cell_at_its_values(tmp_path: Path) -> None:
    spec = make_spec("rl", ["epsilon=0.1,0.2,0.3", "p1=1,1.5"], "0")
    records = [_record(c, 0, 10 * c["epsilon"] + 100 * c["p1"]) for c in spec.cells()
               if c != {"epsilon": 0.2, "p1": 1}]
    table = write_table(tmp_path, spec, records)
    grid = heat_grid(spec, table["cells"], "score")
    assert grid.shape == (2, 3)  # rows: p1, columns: epsilon
    assert grid[1, 2] == pytest.approx(153.0) and grid[0, 0] == pytest.approx(101.0)
    assert math.isnan(grid[0, 1])  # the cell without a run
    assert table["figures"] == ["sweep_score.png", "sweep_other.png"]
