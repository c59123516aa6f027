"""`--view` on the commands: a bad address is one line and exit 2, before anything runs; the
EFSM policy hook reports what exploration decides."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from controller.cli import app
from controller.view.efsm import ViewedPolicy
from controller.view.hub import Hub
from controller.view.state import EfsmPanel


@pytest.mark.parametrize("command", [
    ["run", "--sim", "default", "--steps", "1", "--no-status"],
    ["sim", "--link", "unused-link"],
    ["view", "--mqtt", "mqtt://127.0.0.1:1"],
])
def test_a_bad_view_address_is_refused_with_one_line(command: list[str]) -> None:
    result = CliRunner().invoke(app, [*command, "--view", "localhost"])
    assert result.exit_code == 2, result.output
    assert "--view" in result.output and "HOST:PORT" in result.output


class Alternate:
    name = "alternate"

    def __init__(self) -> None:
        self.n = 0

    def decide(self, situation: object) -> int:
        self.n += 1
        return self.n % 2


@pytest.mark.asyncio
async def test_the_exploration_policy_hook_reports_bps_decisions_and_mispredictions() -> None:
    from controller.efsm.data.symbols import SymbolScheme
    from controller.efsm.explore.policies import Situation

    scheme = SymbolScheme()
    panel, hub = EfsmPanel(), Hub({"type": "scene"})
    policy = ViewedPolicy(Alternate(), scheme, panel, hub)
    red = np.array([1.0, 0.0, 0.0, 0.2])  # red reached, d = 0.2
    # members (K=1, 2^H=2 programs, H=1, n_s + 1): after 0 predict blue, after 1 red
    members = np.array([[[[0.0, 0.0, 1.0, 0.3]], [[1.0, 0.0, 0.0, 0.2]]]])
    first = policy.decide(Situation(np.zeros((0, 5)), red, members))
    assert first == 1 and panel.bps[-1]["decision"] == 1
    assert panel.predicted[1]["symbol"] == scheme.symbol([1.0, 0.0, 0.0])
    blue = np.array([0.0, 0.0, 1.0, 0.3])  # but blue came: the red prediction was wrong
    policy.decide(Situation(np.zeros((1, 5)), blue, members))
    assert panel.bps[-1]["mispredicted"] is True and panel.mispredictions == 1
    assert panel.bps[-1]["symbol"] == scheme.symbol([0.0, 0.0, 1.0])
