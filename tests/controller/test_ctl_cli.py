"""`khepera run` and `khepera replay` through the CLI (in process, on the simulator)."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from controller.cli import app
from controller.recording import load_recording

runner = CliRunner()


def test_run_records_and_replay_plots_and_reproduces(tmp_path: Path) -> None:
    record = tmp_path / "run.jsonl"
    result = runner.invoke(app, ["run", "--sim", "e2", "--behaviour", "braitenberg", "--steps",
                                 "200", "--record", str(record), "--seed", "3", "--no-status"])
    assert result.exit_code == 0, result.output
    assert "steps: 200 (steps)" in result.output and "collisions: 0" in result.output
    assert "missed deadlines: 0" in result.output and "motors stopped: yes" in result.output
    rec = load_recording(record)
    assert len(rec.steps) == 200 and rec.header.meta["source"] == "sim:e2"
    out = tmp_path / "run.png"
    result = runner.invoke(app, ["replay", str(record), "--out", str(out), "--behaviour",
                                 "braitenberg"])
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The same observations through the same behaviour give the same commands.
    assert "200/200 commands as recorded" in result.output


def test_duration_is_in_loop_seconds(tmp_path: Path) -> None:
    result = runner.invoke(app, ["run", "--sim", "default", "--duration", "2.5", "--no-status"])
    assert result.exit_code == 0, result.output
    assert "steps: 50 (duration)" in result.output  # 2.5 s / 50 ms


def test_bad_invocations_are_refused_with_a_reason(tmp_path: Path) -> None:
    result = runner.invoke(app, ["run", "--steps", "1"])
    assert result.exit_code == 2 and "exactly one of --sim" in result.output
    result = runner.invoke(app, ["run", "--sim", "e2", "--port", "/dev/null", "--steps", "1"])
    assert result.exit_code == 2
    result = runner.invoke(app, ["run", "--sim", "e2", "--behaviour", "dance", "--steps", "1"])
    assert result.exit_code == 2 and "unknown behaviour 'dance'" in result.output
    assert "wall-follow" in result.output
    result = runner.invoke(app, ["run", "--port", "/nonexistent/tty", "--behaviour",
                                 "approach", "--steps", "1"])
    assert result.exit_code == 2 and "needs a camera" in result.output
    result = runner.invoke(app, ["run", "--port", str(tmp_path / "no-such-port"), "--steps",
                                 "1", "--no-status"])
    assert result.exit_code == 1 and "no-such-port" in result.output
    damaged = tmp_path / "damaged.jsonl"
    damaged.write_text('{"format": "khepera-recording", "version": 7}\n')
    result = runner.invoke(app, ["replay", str(damaged)])
    assert result.exit_code == 2 and "version 7" in result.output
