"""`khepera reproduce --quick`: every row of the chapter's claims has a verdict, in the shape
the issue asks for, and the page shows the table and the figures."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from controller.cli import app

EFSM_ROWS = {"efsm.preprocessing", "efsm.train_mse", "efsm.test_mse", "efsm.horizons",
             "efsm.programs32", "efsm.plan111", "efsm.resituation"}
RL_ROWS = {"rl.fig3_turn", "rl.fig3_forward", "rl.fig4_qa", "rl.e1", "rl.e2"}


@pytest.mark.slow
@pytest.mark.timeout(1500)
def test_reproduce_quick_writes_a_verdict_for_every_claim(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["reproduce", "--quick", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "reproduce.json").read_text())
    rows = report["rows"]
    assert {r["id"] for r in rows} == EFSM_ROWS | RL_ROWS
    keys = {"id", "what", "chapter", "ours_chapter_mode", "ours_default", "verdict"}
    for r in rows:
        assert keys <= set(r), r
        assert r["verdict"] in ("match", "better", "worse", "not comparable"), r
        assert r["chapter"] is not None and r["ours_default"] is not None, r
    for r in rows:  # every row, RL too, has a chapter-mode number
        assert r["ours_chapter_mode"] is not None, r
    by_id = {r["id"]: r for r in rows}
    assert by_id["efsm.preprocessing"]["ours_chapter_mode"].startswith("30 → ")
    page = (tmp_path / "index.md").read_text()
    for r in rows:
        assert f"| {r['id']} |" in page
    figures = [line[line.index("(") + 1:-1] for line in page.splitlines()
               if line.startswith("![")]
    names = {Path(f).name for f in figures}
    assert {"fig12.png", "fig13.png", "q_c.png", "q_a.png", "q_joint.png"} <= names
    assert any(f.startswith("rl/chapter/e2/") for f in figures)  # the RL chapter mode's figures too
    assert all((tmp_path / f).is_file() for f in figures)
