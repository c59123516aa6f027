"""Fuzz the protocol stack and the emulator's command handler with N random inputs per target.

Targets: the framer, the codec (decode_command, decode_reply, encode_command, encode_reply),
`HostSession`, `RobotSession` and `sim_backend.firmware.Firmware.receive`. Inputs come from one
seeded generator: a third random bytes, the rest valid command and reply lines mutated (bits
flipped, bytes inserted, deleted or duplicated, fields replaced by huge, negative or non-numeric
ones, terminators moved). The codec may raise only `protocol.ProtocolError`s; the framer, the
sessions and the firmware may raise nothing. After the firmware target the firmware must still
answer `B` with `b,5.02,5.01`. Prints a table of counts; exits 1 if anything else was raised.

    .venv/bin/python bench/fuzz.py [--n 100000] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
import traceback
from collections.abc import Callable
from datetime import UTC, datetime

import _bench
import numpy as np

from protocol import (
    COMMANDS,
    HostSession,
    LineFramer,
    ProtocolError,
    RobotSession,
    decode_command,
    decode_reply,
    encode_command,
    encode_reply,
)
from sim_backend.arena import load_arena
from sim_backend.firmware import Firmware, firmware_rng
from sim_backend.world import World

LETTERS = sorted(COMMANDS)
SEEDS = [b"B", b"N", b"H", b"E", b"K", b"O", b"D,10,-10", b"C,1000,-1000", b"G,0,0", b"I,3",
         b"J,20,64,20,64", b"L,1,2", b"P,255,-255", b"R,63", b"W,255,0", b"T,1,2,x",
         b"A,3800,800,100", b"F,3000,20,4000", b"b,5.02,5.01", b"n,1,2,3,4,5,6,7,8",
         b"h,123,-456", b"e,0,0", b"k,1,1,0,1,1,0", b"d", b"z,Protocol error",
         b"Command not found", b"t,1,b,ok"]
ODD_FIELDS = [b"", b"-", b"+5", b" 5", b"5 ", b"1_0", b"0x1f", b"99999999999999999999",
              b"-2147483649", b"8388607", b"-8388608", b"1023", b"1024", b"128", b"-128", b"\xff",
              b"1e3", b"\x00", b"5.0"]
VERSION_REPLY = b"b,5.02,5.01\r\n"




class Inputs:
    """Random byte strings from one generator: noise and mutated protocol lines."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def pick(self, items: list[bytes]) -> bytes:
        return items[int(self.rng.integers(len(items)))]

    def line(self) -> bytes:
        rng = self.rng
        if rng.random() < 0.33:
            return rng.bytes(int(rng.integers(0, 100)))
        data = bytearray(self.pick(SEEDS))
        for _ in range(int(rng.integers(0, 4))):
            op = int(rng.integers(6))
            pos = int(rng.integers(len(data) + 1))
            if op == 0 and data:
                data[min(pos, len(data) - 1)] ^= 1 << int(rng.integers(8))
            elif op == 1:
                data[pos:pos] = bytes([int(rng.integers(256))])
            elif op == 2 and data:
                del data[min(pos, len(data) - 1)]
            elif op == 3:
                fields = bytes(data).split(b",")
                fields[int(rng.integers(len(fields)))] = self.pick(ODD_FIELDS)
                data = bytearray(b",".join(fields))
            elif op == 4:
                data += b"," + self.pick(ODD_FIELDS)
            else:
                data = data * int(rng.integers(2, 12))  # toward and past the 80-char limit
        return bytes(data)

    def stream(self) -> bytes:
        ends = [b"\r", b"\n", b"\r\n", b"", b"\x00\r"]
        return b"".join(self.line() + self.pick(ends) for _ in range(int(self.rng.integers(1, 4))))

    def args(self, reply: bool = False) -> tuple[str, list[int | str]]:
        rng = self.rng
        letter = LETTERS[int(rng.integers(len(LETTERS)))] if rng.random() < 0.9 else \
            chr(int(rng.integers(32, 127)))
        args: list[int | str] = []
        spec = COMMANDS.get(letter)
        fields = (spec.reply if reply else spec.args) if spec is not None else ()
        arity = len(fields) if spec is not None and rng.random() < 0.7 else \
            int(rng.integers(0, 8))
        for _ in range(arity):
            kind = rng.random()
            if kind < 0.6:
                args.append(int(rng.integers(-300, 300)))
            elif kind < 0.8:
                args.append(int(rng.integers(-2**62, 2**62)))
            else:
                args.append(self.line()[:6].decode("latin-1"))
        return letter, args


Target = Callable[[Inputs], None]


def framer_target() -> Target:
    framer = LineFramer()
    return lambda gen: (framer.feed(gen.stream()), None)[1]


def decode_command_target(gen: Inputs) -> None:
    decode_command(gen.line())


def decode_reply_target(gen: Inputs) -> None:
    decode_reply(LETTERS[int(gen.rng.integers(len(LETTERS)))], gen.line())


def encode_command_target(gen: Inputs) -> None:
    letter, args = gen.args()
    encode_command(letter, *args)


def encode_reply_target(gen: Inputs) -> None:
    letter, args = gen.args(reply=True)
    if letter in COMMANDS:
        encode_reply(letter, *args)


def host_target() -> Target:
    session = HostSession()

    def run(gen: Inputs) -> None:
        if len(session.pending) < 4:
            letter = LETTERS[int(gen.rng.integers(len(LETTERS)))]
            spec = COMMANDS[letter]
            session.send(letter, *(f.lo if f.lo is not None else "x" for f in spec.args))
        session.receive(gen.stream())
    return run


def robot_target() -> Target:
    session = RobotSession()
    return lambda gen: (session.receive(gen.stream()), None)[1]


def firmware_target(firmware: Firmware) -> Target:
    def run(gen: Inputs) -> None:
        firmware.receive(gen.stream())
        firmware.advance(0.01)
    return run


def fuzz(name: str, target: Target, gen: Inputs, n: int, typed: bool) -> dict[str, object]:
    counts: collections.Counter[str] = collections.Counter()
    unexpected: list[str] = []
    t0 = time.perf_counter()
    for _ in range(n):
        try:
            target(gen)
            counts["ok"] += 1
        except ProtocolError as exc:
            counts[type(exc).__name__] += 1
            if not typed:
                unexpected.append(f"{type(exc).__name__}: {exc}")
        except Exception as exc:  # what the fuzzer is looking for
            counts[type(exc).__name__] += 1
            unexpected.append("".join(traceback.format_exception(exc))[-800:])
    return {"target": name, "inputs": n, "seconds": time.perf_counter() - t0,
            "counts": dict(counts), "unexpected": unexpected}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=100_000, help="inputs per target")
    parser.add_argument("--seed", type=int, default=0)
    opts = parser.parse_args()
    rng = np.random.default_rng(opts.seed)
    gen = Inputs(rng)
    firmware = Firmware(World(load_arena("default"), seed=opts.seed),
                        rng=firmware_rng(opts.seed))
    # (name, target, may it raise typed ProtocolErrors?)
    targets: list[tuple[str, Target, bool]] = [
        ("LineFramer.feed", framer_target(), False),
        ("decode_command", decode_command_target, True),
        ("decode_reply", decode_reply_target, True),
        ("encode_command", encode_command_target, True),
        ("encode_reply", encode_reply_target, True),
        ("HostSession.receive", host_target(), False),
        ("RobotSession.receive", robot_target(), False),
        ("Firmware.receive", firmware_target(firmware), False),
    ]
    print(f"# bench/fuzz.py --n {opts.n} --seed {opts.seed}; "
          f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC; {_bench.machine()}")
    failed = False
    for name, target, typed in targets:
        result = fuzz(name, target, gen, opts.n, typed)
        counts = ", ".join(f"{k} {v}" for k, v in sorted(result["counts"].items()))  # type: ignore[attr-defined]
        print(f"{name:22s} {result['inputs']:>8,} inputs {result['seconds']:6.1f} s  {counts}")
        for text in result["unexpected"][:3]:  # type: ignore[index]
            print("  UNEXPECTED:", text)
        failed |= bool(result["unexpected"])
    firmware.receive(b"\r\n")  # ends any half line left by the last input
    version = firmware.receive(b"B\r")
    print(f"after fuzzing the firmware answers B with {version!r}")
    failed |= version != VERSION_REPLY
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
