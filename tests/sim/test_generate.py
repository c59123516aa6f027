"""Generated arenas: seeded, inside their rules, and bad requests named."""

from __future__ import annotations

import hashlib
import json
import math
from collections import Counter

import pytest

from protocol.palette import BY_NAME
from sim_backend.arena import ArenaError, check_start
from sim_backend.generate import (
    CORNER_MM,
    INSET_JITTER_MM,
    INSET_MM,
    LANDMARK_COLOURS,
    SPACING_MM,
    generate_arena,
)


def wall_distance(x: float, y: float, bounds: tuple[float, float, float, float]) -> float:
    xmin, ymin, xmax, ymax = bounds
    return min(x - xmin, xmax - x, y - ymin, ymax - y)


@pytest.mark.parametrize(("n", "k", "rooms"), [(3, 3, 1), (5, 3, 1), (10, 3, 1), (10, 3, 2),
                                                (8, 2, 3), (10, 10, 1), (12, 6, 2)])
def test_layouts_keep_their_rules(n: int, k: int, rooms: int) -> None:
    for seed in range(5):
        arena = generate_arena(n, k, rooms, seed)
        assert len(arena.objects) == n and [o.id for o in arena.objects] == list(range(1, n + 1))
        colours = Counter(o.name.split()[1] for o in arena.objects)
        assert len(colours) == k  # every colour used; K < N repeats some
        assert set(colours) == set(LANDMARK_COLOURS[:k])
        assert all(o.colour == BY_NAME[o.name.split()[1]].rgb for o in arena.objects)
        bounds = arena.bounds()
        for o in arena.objects:
            inset = wall_distance(o.x, o.y, bounds)
            assert INSET_MM - INSET_JITTER_MM - 1e-6 <= inset <= INSET_MM + INSET_JITTER_MM + 1e-6
        for a in arena.objects:
            for b in arena.objects:
                if a.id < b.id:
                    assert math.hypot(a.x - b.x, a.y - b.y) >= SPACING_MM
        # 4 outer walls and two pieces per partition, whose doorway leaves the body through
        assert len(arena.walls) == 4 + 2 * (rooms - 1)
        check_start(arena, 35.0)
        s = arena.start
        assert all(math.hypot(o.x - s.x, o.y - s.y) > CORNER_MM / 2 for o in arena.objects)


def test_the_same_seed_gives_the_same_arena_and_another_seed_another() -> None:
    a = generate_arena(6, 3, 2, seed=11)
    assert a == generate_arena(6, 3, 2, seed=11)
    assert a.objects != generate_arena(6, 3, 2, seed=12).objects


def test_arenas_of_up_to_three_colours_are_those_of_before_the_palette() -> None:
    """K <= 3 draws red, green, blue as it always did: the same layouts and colours for the
    same seeds (digest recorded before the ten-colour palette, commit b85fe12)."""
    h = hashlib.sha256()
    for n, k, rooms in [(3, 3, 1), (5, 3, 1), (10, 3, 1), (10, 3, 2), (8, 2, 3), (4, 2, 1)]:
        for seed in range(4):
            h.update(json.dumps(generate_arena(n, k, rooms, seed).model_dump(mode="json"),
                                sort_keys=True).encode())
    assert h.hexdigest() == "486864e5da96267a82706a209d2483486b029cb4346166290d21e714142a4b1c"


def test_requests_it_cannot_honour_are_named() -> None:
    with pytest.raises(ArenaError, match=r"--colours 11: expected 2\.\.10"):
        generate_arena(12, 11)
    with pytest.raises(ArenaError, match=r"--colours 1: expected 2\.\.10"):
        generate_arena(5, 1)
    with pytest.raises(ArenaError, match="--colours 3 is more than --landmarks 2"):
        generate_arena(2, 3)
    with pytest.raises(ArenaError, match=r"--landmarks 0"):
        generate_arena(0, 2)
    with pytest.raises(ArenaError, match=r"--rooms 9"):
        generate_arena(4, 2, rooms=9)
