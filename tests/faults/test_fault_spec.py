"""The `--faults` grammar and the injector's effect on reply lines (sim_backend.faults)."""

from __future__ import annotations

import asyncio

import pytest
from typer.testing import CliRunner

from controller.cli import app
from sim_backend.faults import FaultInjector, FaultSpec, FaultSpecError, fault_rng, parse_faults

REPLY = b"n,12,0,345,1023,7,0,88,150\r\n"


def test_the_documented_example_parses() -> None:
    spec = parse_faults("drop=0.05,corrupt=0.05,truncate=0.02,delay=0.02@0.3,garbage=0.01,"
                        "close=12.5")
    assert spec == FaultSpec(drop=0.05, corrupt=0.05, truncate=0.02, delay=0.02, delay_s=0.3,
                             garbage=0.01, close_after_s=12.5)
    assert parse_faults(spec.describe()) == spec


@pytest.mark.parametrize(("text", "message"), [
    ("drop=0.05,jitter=0.1", "unknown fault 'jitter'"),
    ("drop", "not KEY=VALUE"),
    ("drop=five", "'five' is not a number"),
    ("drop=nan", "not a finite number"),
    ("drop=1.5", "drop: Input should be less than or equal to 1"),
    ("corrupt=-0.1", "corrupt: Input should be greater than or equal to 0"),
    ("delay=0.1", "delay needs RATE@SECONDS"),
    ("delay=0.1@0", "positive duration"),
    ("drop=0.6,corrupt=0.6", "exceeds 1"),
    ("drop=0.1,drop=0.2", "given twice"),
    ("drop=0.1,,corrupt=0.1", "empty item"),
    ("close=0", "close_after_s: Input should be greater than 0"),
])
def test_a_bad_spec_is_a_clear_error(text: str, message: str) -> None:
    with pytest.raises(FaultSpecError, match=message.replace("(", r"\(")):
        parse_faults(text)


def test_khepera_sim_refuses_a_bad_spec_naming_the_option() -> None:
    result = CliRunner().invoke(app, ["sim", "--link", "/tmp/never-made", "--faults",
                                      "drop=2"])
    assert result.exit_code == 2
    assert "--faults" in result.output and "drop" in result.output


def outputs(spec: str, n: int, seed: int = 7) -> tuple[FaultInjector, list[bytes]]:
    injector = FaultInjector(parse_faults(spec), fault_rng(seed))
    return injector, [injector.apply(REPLY)[0] for _ in range(n)]


def test_rates_are_met_and_each_fault_does_what_it_says() -> None:
    n = 20_000
    injector, out = outputs("drop=0.05,corrupt=0.05,truncate=0.05", n)
    counts = injector.counts
    assert counts.replies == n
    # Binomial sd at p=0.05, n=20,000 is 0.0015: 0.04..0.06 is more than 6 sd either side.
    for count in (counts.dropped, counts.corrupted, counts.truncated):
        assert 0.04 < count / n < 0.06
    body = REPLY[:-2]
    seen = {"dropped": 0, "flipped": 0, "truncated": 0, "intact": 0}
    for data in out:
        if not data:
            seen["dropped"] += 1
        elif data == REPLY:
            seen["intact"] += 1
        elif len(data) == len(REPLY) and data.endswith(b"\r\n"):
            diff = [a ^ b for a, b in zip(data[:-2], body, strict=True) if a != b]
            assert 1 <= len(diff) <= 2 and all(bin(d).count("1") == 1 for d in diff), data
            seen["flipped"] += 1
        else:
            cut = data.removesuffix(b"\r\n")
            assert 1 <= len(cut) < len(body) and body.startswith(cut), data
            seen["truncated"] += 1
    assert seen == {"dropped": counts.dropped, "flipped": counts.corrupted,
                    "truncated": counts.truncated, "intact": n - counts.dropped - counts.corrupted
                    - counts.truncated}
    injector, _ = outputs("garbage=0.05", n)
    assert 0.04 < injector.counts.garbage / n < 0.06


def test_garbage_is_a_line_of_its_own_before_the_reply() -> None:
    injector, out = outputs("garbage=1", 200)
    assert injector.counts.garbage == 200
    for data in out:
        garbage, reply = data[:-len(REPLY)], data[-len(REPLY):]
        assert reply == REPLY
        assert garbage.endswith(b"\r\n") and 3 <= len(garbage) <= 22
        assert b"\r" not in garbage[:-2] and b"\n" not in garbage[:-2]


def test_same_seed_same_faults_other_seed_other_faults() -> None:
    spec = "drop=0.1,corrupt=0.1,truncate=0.1,delay=0.1@0.2,garbage=0.1"
    assert outputs(spec, 500, seed=3)[1] == outputs(spec, 500, seed=3)[1]
    assert outputs(spec, 500, seed=3)[1] != outputs(spec, 500, seed=4)[1]


async def test_a_delayed_reply_holds_later_ones_behind_it() -> None:
    injector = FaultInjector(parse_faults("delay=1@0.15"), fault_rng(0))
    loop = asyncio.get_running_loop()
    arrived: list[tuple[float, bytes]] = []
    sink = injector.wrap(lambda data: arrived.append((loop.time(), data)))
    t0 = loop.time()
    sink(b"a\r\n")
    await asyncio.sleep(0.05)
    injector.spec = parse_faults("drop=0")  # the next reply is not delayed itself...
    sink(b"b\r\n")
    await asyncio.sleep(0.3)
    assert [data for _, data in arrived] == [b"a\r\n", b"b\r\n"]  # ...but waits, in order
    assert all(0.14 < t - t0 < 0.25 for t, _ in arrived)
    assert injector.counts.delayed == 1


def test_corrupt_in_flips_one_bit_of_a_chunk_of_input() -> None:
    spec = parse_faults("corrupt_in=0.1")
    assert parse_faults(spec.describe()) == spec
    injector = FaultInjector(spec, fault_rng(1))
    sent = b"N\rH\rD,5,-5\r"
    got = [injector.receive(sent) for _ in range(5000)]
    damaged = [g for g in got if g != sent]
    assert len(damaged) == injector.counts.corrupted_in
    assert 400 < len(damaged) < 600  # 10 % of 5,000; the binomial sd is 21
    for data in damaged:
        diff = [a ^ b for a, b in zip(data, sent, strict=True) if a != b]
        assert len(diff) == 1 and bin(diff[0]).count("1") == 1
    assert injector.counts.replies == 0  # input faults leave the reply counters alone
