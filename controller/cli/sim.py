"""`khepera sim`: serve one simulated robot as a serial device (pty, TCP) and its camera."""

from __future__ import annotations

import asyncio
import logging
import signal
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from controller.cli.app import app
from controller.experiments.errors import InputError
from protocol import DEFAULT_ERROR_FORMS, ErrorForms, load_robot_model

# The simulator is imported by the command itself, so that every other `khepera` command (a
# hardware `run` above all) starts without pymunk.
if TYPE_CHECKING:
    from sim_backend.emulator import Emulator

log = logging.getLogger(__name__)


def parse_host_port(text: str, option: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise InputError(f"{option}: expected HOST:PORT (port 0..65535, 0 = any free), "
                         f"got {text!r}")
    return host, int(port)


@app.command()
def sim(
    link: Annotated[Path, typer.Option("--link", help="Path of the symlink to the pty to serve.")],
    arena: Annotated[str, typer.Option("--arena", help="Shipped arena name or a JSON file.")
                     ] = "default",
    tcp: Annotated[str | None, typer.Option("--tcp", help="Also serve on TCP HOST:PORT "
                   "(pyserial socket://HOST:PORT); port 0 picks one.")] = None,
    camera: Annotated[str | None, typer.Option("--camera", help="Serve the camera as MJPEG "
                      "over HTTP on HOST:PORT (/stream.mjpg, /frame.jpg, /frame.png).")] = None,
    baud: Annotated[int | None, typer.Option("--baud", min=1, help="Pace both directions at "
                    "11 bit times per character, like the real link.")] = None,
    speed: Annotated[float, typer.Option("--speed", min=0.001, help="Simulated seconds per "
                     "wall-clock second.")] = 1.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of every random number in the run.")
                    ] = 0,
    robot: Annotated[str | None, typer.Option("--robot", help="Robot preset or JSON file "
                     "(default: the arena's).")] = None,
    lockstep: Annotated[bool, typer.Option("--lockstep", help="Advance the world exactly 10 ms "
                        "per command line instead of in real time (reproducible).")] = False,
    unknown_reply: Annotated[str, typer.Option("--unknown-reply", help="Reply to an unknown "
                             "command letter.")] = DEFAULT_ERROR_FORMS.unknown_command,
    error_reply: Annotated[str, typer.Option("--error-reply", help="Reply to a bad or "
                           "over-long command line.")] = DEFAULT_ERROR_FORMS.protocol_error,
    faults: Annotated[str | None, typer.Option("--faults", help="Inject faults into replies, "
                      "e.g. drop=0.05,corrupt=0.05,truncate=0.02,delay=0.02@0.3,garbage=0.01,"
                      "close=12.5 (rates per reply; delay RATE@SECONDS; close after SECONDS "
                      "unplugs the pty). See sim_backend/faults.py.")] = None,
    view: Annotated[str | None, typer.Option("--view", help="Serve a live web view on "
                    "HOST:PORT (pause, step, speed factor, drag the robot); port 0 picks "
                    "one.")] = None,
) -> None:
    """Serve a simulated Khepera on a pty (and TCP, and its camera) until SIGINT/SIGTERM."""
    from sim_backend.arena import load_arena
    from sim_backend.emulator import Emulator
    from sim_backend.faults import FaultInjector, FaultSpecError, fault_rng, parse_faults
    from sim_backend.firmware import Firmware, firmware_rng
    from sim_backend.world import World

    tcp_addr = parse_host_port(tcp, "--tcp") if tcp else None
    if view is not None:
        parse_host_port(view, "--view")
    try:
        injector = FaultInjector(parse_faults(faults), fault_rng(seed)) if faults else None
    except FaultSpecError as exc:
        raise InputError(f"--faults: {exc}") from None
    camera_addr = parse_host_port(camera, "--camera") if camera else None
    for text, option in ((unknown_reply, "--unknown-reply"), (error_reply, "--error-reply")):
        if not text.isascii() or not text.isprintable() or not text:
            raise InputError(f"{option}: must be non-empty printable ASCII")
    if link.is_dir():
        raise InputError(f"--link {link}: is a directory")
    world_arena = load_arena(arena)
    model = load_robot_model(robot) if robot else None
    world = World(world_arena, model, seed=seed)
    forms = ErrorForms(unknown_command=unknown_reply, protocol_error=error_reply)
    firmware = Firmware(world, forms=forms, rng=firmware_rng(seed))
    emulator = Emulator(firmware, link=link, tcp=tcp_addr, camera=camera_addr, baud=baud,
                        speed=speed, lockstep=lockstep, forms=forms, faults=injector)
    asyncio.run(_serve(emulator, world_arena.name, view))


async def _serve(emulator: Emulator, arena_name: str, view: str | None = None) -> None:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await emulator.start()
    except (OSError, ValueError) as exc:
        await emulator.close()
        raise InputError(f"cannot serve: {exc}") from None
    model = emulator.firmware.model
    mode = "lock-step, 10 ms per command" if emulator.lockstep else f"speed x{emulator.speed:g}"
    faults = f", faults {emulator.faults.spec.describe()}" if emulator.faults else ""
    print(f"serving {model.name} in arena {arena_name!r} ({mode}, "
          f"baud {emulator.baud or 'unpaced'}{faults})", flush=True)
    for line in emulator.describe():
        print(line, flush=True)
    page = None
    if view is not None:
        from controller.view.live import EmulatorView

        page = EmulatorView(view, emulator, f"khepera sim ({arena_name})")
        try:
            print(f"view: {await page.start()}", flush=True)
        except BaseException:
            await emulator.close()
            raise
    print("ready", flush=True)
    try:
        await emulator.run(stop)
    finally:
        if page is not None:
            await page.close()
    print("stopped", flush=True)
