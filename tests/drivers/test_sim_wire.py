"""`SimRobot` without the reply's text gives what the text would have given.

By default the in-process robot takes the firmware's reply values (`Firmware.respond`,
validated by `protocol.make_reply`) instead of encoding each reply as its line and decoding
it again (`wire=True`). Here both ways answer the same commands on twin worlds, and the same
seeded exploration runs both ways to the same digest.
"""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from protocol import (
    COMMANDS,
    Command,
    ErrorForms,
    ErrorReply,
    MalformedReply,
    Reply,
    WrongArity,
    decode_reply,
    encode_reply,
    make_reply,
)
from sim_backend.arena import load_arena
from sim_backend.firmware import Firmware, firmware_rng
from sim_backend.world import World
from tests.controller.test_ctl_exploration_digest import EXPECTED, _Digest

#: one valid command of each letter, in an order that moves the robot and changes state
SCRIPT: list[tuple[str, tuple[int | str, ...]]] = [
    ("B", ()), ("D", (12, -7)), ("N", ()), ("O", ()), ("H", ()), ("E", ()), ("K", ()),
    ("G", (2**31 - 5, -(2**31))), ("H", ()), ("C", (300, -200)), ("K", ()), ("J", (10, 32, 15, 64)),
    ("A", (3000, 700, 90)), ("F", (2500, 30, 3000)), ("I", (0,)), ("I", (5,)), ("L", (0, 2)),
    ("L", (1, 1)), ("W", (171, 7)), ("R", (7,)), ("P", (100, -255)), ("E", ()), ("K", ()),
    ("T", (1, "B")), ("D", (0, 0)), ("N", ()),
]


def _firmware(seed: int) -> Firmware:
    return Firmware(World(load_arena("default"), seed=seed), rng=firmware_rng(seed))


def test_the_script_uses_every_command() -> None:
    assert {letter for letter, _ in SCRIPT} == set(COMMANDS)


@pytest.mark.parametrize("seed", [0, 5])
def test_respond_is_the_decoded_line(seed: int) -> None:
    by_values, by_line = _firmware(seed), _firmware(seed)
    for letter, args in SCRIPT:
        for _ in range(3):  # each command at a few instants: time, noise and motion move on
            cmd = Command(letter, args)
            reply = by_values.respond(cmd)
            line = by_line.handle(cmd)
            assert line.endswith(b"\r\n")
            decoded = decode_reply(letter, line.removesuffix(b"\r\n"), by_line.forms)
            assert reply == decoded, (letter, args, line)
            # the same types too: a numpy integer or a bool would compare equal to an int
            if isinstance(reply, Reply):
                assert _types(reply) == _types(decoded)  # type: ignore[arg-type]
            by_values.advance(0.03)
            by_line.advance(0.03)
    assert isinstance(by_values.respond(Command("T", (1, "B"))), ErrorReply)


def _types(reply: Reply) -> list[type]:
    return [type(v) for v in reply.values]


def test_make_reply_takes_plain_ints_as_they_are() -> None:
    values = (0, 1023, 5, 6, 7, 8, 9, 10)
    reply = make_reply("N", *values)
    assert reply == Reply("N", values)
    assert reply == decode_reply("N", encode_reply("N", *values).removesuffix(b"\r\n"))


def test_make_reply_refuses_what_encode_reply_refuses() -> None:
    with pytest.raises(MalformedReply, match="outside"):
        make_reply("N", 0, 0, 0, 0, 0, 0, 0, 1024)
    with pytest.raises(WrongArity):
        make_reply("H", 1)
    with pytest.raises(MalformedReply, match="integer"):
        make_reply("H", True, 1)
    with pytest.raises(MalformedReply, match="integer"):
        make_reply("H", np.int64(-4), 9)  # as encode_reply: the firmware must hand out ints


def test_make_reply_keeps_text_fields() -> None:
    assert make_reply("B", "5.02", "5.01") == Reply("B", ("5.02", "5.01"))
    with pytest.raises(MalformedReply, match="printable text"):
        make_reply("B", "5,02", "5.01")


def test_error_lines_that_read_as_replies_keep_the_text() -> None:
    from drivers.sim import SimRobot

    world = World(load_arena("default"), seed=0)
    assert not SimRobot(world).wire
    assert SimRobot(world, wire=True).wire
    odd = ErrorForms(unknown_command="?", protocol_error="d")  # "d" is D's whole reply
    assert SimRobot(World(load_arena("default"), seed=0), forms=odd).wire


async def _explore(seed: int, bps: int, wire: bool) -> tuple[int, str]:
    from controller.efsm.explore.run import dataset_meta, explore, random_decider
    from controller.experiments.efsm import sim_truth

    truth = sim_truth("efsm", seed)
    truth.sim.wire = wire  # type: ignore[attr-defined]  # a SimRobot
    agent, digest = truth.agent, _Digest()
    agent.observers.append(digest)
    async with agent:
        data = await explore(agent, bps, random_decider(np.random.default_rng(seed)),
                             dataset_meta(agent, "sim:efsm", seed))
    firmware = truth.sim.firmware  # type: ignore[attr-defined]
    digest.hash.update(repr((data.points, truth.pose(), firmware.state)).encode())
    return digest.steps, digest.hash.hexdigest()


@pytest.mark.parametrize("wire", [False, True])
def test_exploration_is_the_recorded_run_either_way(wire: bool) -> None:
    assert asyncio.run(_explore(3, 4, wire)) == EXPECTED[3, 4]
