"""Figure 13 as the chapter draws it: programs of length 5 beginning with 1 (16 leaves),
unclear predicted outputs marked E."""

from pathlib import Path

import numpy as np

from controller.efsm.data.symbols import SymbolScheme
from controller.efsm.figures import draw_tree, program_tree
from controller.efsm.models.forecaster import FloatArray, IntArray
from controller.efsm.truth.graph import GraphForecaster, chapter_graph


class _Unsure:
    """After a 0 it predicts an unclear output (red and green alike), after a 1 blue reached."""

    n_s = 3

    def start(self, history: FloatArray, current: FloatArray) -> "_Unsure":
        self.rows = 1
        return self

    def step(self, decisions: IntArray) -> FloatArray:
        return np.array([[0.5, 0.45, 0.0, 0.1] if a == 0 else [0.0, 0.0, 1.0, 0.2]
                         for a in decisions])

    def select(self, rows: IntArray) -> "_Unsure":
        return self

    @property
    def size(self) -> int:
        return 1


def test_tree_has_16_leaves_of_programs_beginning_with_1_and_marks_unclear_e() -> None:
    nodes = program_tree(_Unsure(), np.empty((0, 5)), np.zeros(4), SymbolScheme())
    leaves = [n for n in nodes if len(n.program) == 5]
    assert len(leaves) == 16 and len(nodes) == 1 + 2 + 4 + 8 + 16
    assert {n.program for n in leaves} == {(1, *map(int, f"{i:04b}")) for i in range(16)}
    assert all((n.symbol == "E") == (n.program[-1] == 0) for n in nodes)
    assert all(n.symbol == "B" and n.d == 0.2 for n in nodes if n.program[-1] == 1)


def test_tree_of_the_true_chapter_graph_follows_its_arcs(tmp_path: Path) -> None:
    g = chapter_graph()
    nodes = draw_tree(GraphForecaster(g, "O1w"), np.empty((0, 5)), np.zeros(4), g.scheme,
                      tmp_path / "fig13.png")
    assert (tmp_path / "fig13.png").stat().st_size > 10_000
    by_program = {n.program: n for n in nodes}
    # 1-1-1 from O1w: approach red, find another (blue), find another (green)
    assert [by_program[p].symbol for p in ((1,), (1, 1), (1, 1, 1))] == ["R", "B", "G"]
    for n in nodes:
        state, d = g.rollout("O1w", n.program)[-1]
        assert n.symbol == g.symbol(state) and n.d == d
