"""The firmware on the real World: replies, motion control, counters, errors."""

from __future__ import annotations

import math

import pytest

from protocol import ErrorForms, decode_reply
from sim_backend.arena import load_arena
from sim_backend.firmware import TICK_S, Firmware, firmware_rng
from sim_backend.world import World


def make(seed: int = 1, forms: ErrorForms | None = None) -> Firmware:
    world = World(load_arena("default"), seed=seed)
    if forms is None:
        return Firmware(world, rng=firmware_rng(seed))
    return Firmware(world, forms=forms, rng=firmware_rng(seed))


def ask(fw: Firmware, line: str) -> str:
    reply = fw.receive(line.encode() + b"\r")
    assert reply.endswith(b"\r\n") and reply.count(b"\n") == 1, reply
    return reply[:-2].decode()


def ints(fw: Firmware, line: str) -> tuple[int, ...]:
    decoded = decode_reply(line[0], ask(fw, line).encode())
    return decoded.ints()  # type: ignore[union-attr]


def profile_ticks(distance: int, vmax: int, acc: int) -> float:
    """Ticks of an ideal trapezoidal move (acc in 1/256 pulse per tick per tick)."""
    a = acc / 256
    if vmax * vmax / a >= distance:  # never reaches vmax: a triangle
        return 2 * math.sqrt(distance / a)
    return 2 * vmax / a + (distance - vmax * vmax / a) / vmax


def run_until_on_target(fw: Firmware, limit_s: float) -> float:
    for tick in range(1, round(limit_s / TICK_S) + 1):
        fw.advance(TICK_S)
        k = ints(fw, "K")
        if k[0] == 1 and k[3] == 1:
            return tick * TICK_S
    raise AssertionError(f"not on target after {limit_s} s: {k}")


def test_versions_and_turret() -> None:
    fw = make()
    assert fw.receive(b"B\r") == b"b,5.02,5.01\r\n"
    assert fw.receive(b"T,1,B\r") == b"z,Turret order not supported\r\n"


@pytest.mark.parametrize(("distance", "vmax", "acc"), [(1000, 20, 64), (5000, 10, 32)])
def test_position_mode_reaches_target_on_the_j_profile(distance: int, vmax: int,
                                                       acc: int) -> None:
    fw = make()
    ask(fw, f"J,{vmax},{acc},{vmax},{acc}")
    assert ask(fw, f"C,{distance},{-distance}") == "c"
    expected = profile_ticks(distance, vmax, acc) * TICK_S  # 1.26 s and 5.80 s
    took = run_until_on_target(fw, 2 * expected)
    assert expected * 0.95 <= took <= expected * 1.1
    left, right = ints(fw, "H")
    assert abs(left - distance) <= 1 and abs(right + distance) <= 1
    k = ints(fw, "K")
    assert k[1] == 0 and k[4] == 0  # position mode
    assert abs(k[2]) <= 1 and abs(k[5]) <= 1
    # Held there: a second later it has not moved.
    fw.advance(1.0)
    assert ints(fw, "H") == (left, right)


def test_position_mode_never_exceeds_vmax() -> None:
    fw = make()
    ask(fw, "J,15,64,15,64")
    ask(fw, "C,3000,3000")
    fastest = 0
    for _ in range(150):
        fw.advance(TICK_S)
        fastest = max(fastest, *ints(fw, "E"))
    assert 14 <= fastest <= 16  # 15 ± the ±5 % wheel noise, rounded


def test_speed_mode_one_second_at_10_is_1000_pulses() -> None:
    fw = make()
    assert ask(fw, "D,10,10") == "d"
    fw.advance(1.0)
    left, right = ints(fw, "H")
    assert 970 <= left <= 1030 and 970 <= right <= 1030
    speed = ints(fw, "E")
    assert all(9 <= s <= 11 for s in speed)
    _, m_l, _, _, m_r, _ = ints(fw, "K")
    assert (m_l, m_r) == (1, 1)  # speed mode


def test_pwm_full_scale_runs_at_max_speed() -> None:
    fw = make()
    ask(fw, "P,255,255")
    fw.advance(0.1)
    left, right = ints(fw, "E")
    assert 120 <= left <= 134 and 120 <= right <= 134  # 127 ± 5 %
    ask(fw, "P,-51,-51")  # a fifth of full scale: 127 / 5 = 25.4
    fw.advance(0.1)
    left, right = ints(fw, "E")
    assert -27 <= left <= -24 and -27 <= right <= -24


def test_counters_set_and_wrap_at_32_bits() -> None:
    fw = make()
    ask(fw, "G,2147483600,-5")
    assert ints(fw, "H") == (2147483600, -5)
    ask(fw, "D,10,10")
    fw.advance(0.1)  # ~100 pulses: the left counter passes 2^31 - 1 and wraps
    left, right = ints(fw, "H")
    # 2147483600 + 100 - 2^32 = -2147483596 (the motors take up to a tick to respond)
    assert -2147483596 - 15 <= left <= -2147483596 + 10
    assert 85 <= right <= 105


def test_analogue_channels_and_sensors_within_range() -> None:
    fw = make()
    for channel in range(6):
        values = {ints(fw, f"I,{channel}")[0] for _ in range(30)}
        assert all(0 <= v <= 1023 for v in values)
        assert max(values) - min(values) <= 4  # plausible constants + ±2 noise
    for letter in "NO":
        values = ints(fw, letter)
        assert len(values) == 8 and all(0 <= v <= 1023 for v in values)


def test_proximity_is_refreshed_every_20_ms() -> None:
    world = World(load_arena("default"), seed=1)
    fw = Firmware(world, rng=firmware_rng(1))
    x_max = max(max(w.x1, w.x2) for w in world.arena.walls)
    world.set_pose(x_max - 45, world.pose[1], 0.0)
    first = ints(fw, "N")
    assert ints(fw, "N") == first  # same 20 ms slot: same values
    assert first[2] > 200 and first[3] > 200  # the front sensors see the wall 10 mm away
    readings = set()
    for _ in range(10):
        fw.advance(0.02)
        readings.add(ints(fw, "N"))
    assert len(readings) > 1  # new noisy values each slot


def test_settings_stored() -> None:
    fw = make()
    ask(fw, "A,1,2,3")
    ask(fw, "F,4,5,6")
    assert fw.state.speed_gains == (1, 2, 3) and fw.state.position_gains == (4, 5, 6)
    ask(fw, "L,1,1")
    ask(fw, "L,0,2")
    assert fw.state.leds == (True, True)
    ask(fw, "L,0,2")
    ask(fw, "L,1,0")
    assert fw.state.leds == (False, False)
    assert ask(fw, "W,171,63") == "w"
    assert ask(fw, "R,63") == "r,171" and ask(fw, "R,62") == "r,0"


def test_error_replies_default_and_configured() -> None:
    fw = make()
    assert fw.receive(b"X\r") == b"Command not found\r\n"
    assert fw.receive(b"D,200,0\r") == b"z,Protocol error\r\n"
    assert fw.receive(b"I\r") == b"z,Protocol error\r\n"
    assert fw.receive(b"N" + b",1" * 50 + b"\r") == b"z,Protocol error\r\n"
    assert fw.receive(b"\x00#junk\rB\r") == b"z,Protocol error\r\nb,5.02,5.01\r\n"
    other = make(forms=ErrorForms(unknown_command="?", protocol_error="z,bad"))
    assert other.receive(b"X\rD,1\rB\r") == b"?\r\nz,bad\r\nb,5.02,5.01\r\n"


def test_advance_runs_whole_ticks_and_carries_the_rest() -> None:
    fw = make()
    assert fw.advance(0.004) == 0
    assert fw.advance(0.004) == 0
    assert fw.advance(0.004) == 1  # 12 ms: one tick, 2 ms carried
    assert fw.world.time == pytest.approx(0.01)
    assert fw.time == pytest.approx(0.012)
    with pytest.raises(ValueError, match="negative"):
        fw.advance(-0.01)
