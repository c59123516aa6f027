"""`khepera arena show|frame|list`: look at arenas and at what the simulated camera sees."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from controller.cli.app import app, run_async
from protocol.files import check_output_path
from protocol.robot_model import RobotModel, load_robot_model

# The simulator is imported by the commands, so that the other `khepera` commands start
# without pymunk.
if TYPE_CHECKING:
    from sim_backend.arena import Arena

arena_app = typer.Typer(help="Shipped and user arenas: draw them, render camera frames.",
                        no_args_is_help=True)
app.add_typer(arena_app, name="arena")


def _load(name: str, robot: str | None) -> tuple[Arena, RobotModel]:
    from sim_backend.arena import load_arena
    arena = load_arena(name)
    return arena, load_robot_model(robot or arena.robot)


@arena_app.command("list")
def list_arenas() -> None:
    """Print the shipped arenas with their robot preset and contents."""
    from sim_backend.arena import SHIPPED_ARENAS, load_arena
    for name in SHIPPED_ARENAS:
        a = load_arena(name)
        typer.echo(f"{name:8} robot={a.robot:10} walls={len(a.walls):3} "
                   f"objects={len(a.objects):2} lamps={len(a.lamps)}")


@arena_app.command()
def show(
    name: str = typer.Argument(..., help="Shipped arena name or a JSON file."),
    out: Annotated[Path, typer.Option("--out", help="PNG file to write.")] = Path("arena.png"),
    robot: str | None = typer.Option(None, "--robot", help="Robot preset (default: the arena's)."),
) -> None:
    """Draw an arena (walls, objects, lamps, start pose) as a PNG."""
    check_output_path(out)
    arena, model = _load(name, robot)
    from sim_backend.plot import draw_arena  # matplotlib: only for the commands that draw

    draw_arena(arena, out, model)
    typer.echo(f"wrote {out}")


@arena_app.command()
def frame(
    name: str = typer.Argument(..., help="Shipped arena name or a JSON file."),
    out: Annotated[Path, typer.Option("--out", help="PNG file to write.")] = Path("frame.png"),
    x: float | None = typer.Option(None, help="Robot x (default: the start pose)."),
    y: float | None = typer.Option(None, help="Robot y (default: the start pose)."),
    theta_deg: float | None = typer.Option(None, "--theta-deg", help="Heading, degrees CCW."),
    seed: int = typer.Option(0, help="Seed of the camera noise."),
    scale: int = typer.Option(4, min=1, max=16, help="Enlarge each pixel scale × scale."),
    robot: str | None = typer.Option(None, "--robot", help="Robot preset (default: the arena's)."),
) -> None:
    """Render one camera frame from a pose as a PNG."""
    check_output_path(out)
    from sim_backend.world import World
    arena, model = _load(name, robot)
    world = World(arena, model, seed=seed)
    sx, sy, st = world.pose
    world.set_pose(sx if x is None else x, sy if y is None else y,
                   st if theta_deg is None else math.radians(theta_deg))
    from sim_backend.plot import save_frame

    save_frame(world.camera(), out, scale)
    typer.echo(f"wrote {out}")


@arena_app.command()
def generate(
    landmarks: int = typer.Option(..., "--landmarks", min=1, help="Number of landmarks N."),
    colours: int = typer.Option(3, "--colours", min=2,
                                help="Colours K (K < N repeats colours)."),
    rooms: int = typer.Option(1, "--rooms", min=1, help="Rooms R, joined by doorways."),
    seed: int = typer.Option(0, "--seed", help="Seed of the layout (and of the check's run)."),
    out: Annotated[Path, typer.Option("--out", help="Arena JSON file to write.")] = Path(
        "arena.json"),
    attempts: int = typer.Option(10, "--attempts", min=1,
                                 help="Layouts to try before giving up."),
) -> None:
    """Generate an arena and keep it only when the simulated robot observes and reaches every
    landmark (the true EFSM graph from the start pose is built to check)."""
    check_output_path(out)
    from controller.experiments.arenas import generate_validated, write_arena

    arena, check, tried = run_async(generate_validated(landmarks, colours, rooms, seed,
                                                       attempts))
    write_arena(arena, out)
    xmin, ymin, xmax, ymax = arena.bounds()
    typer.echo(f"wrote {out}: {len(arena.objects)} landmarks of {colours} colours in "
               f"{xmax - xmin:g} × {ymax - ymin:g} mm, {rooms} room(s); true EFSM graph "
               f"{check.states} states, {check.transitions} transitions "
               f"(layout {len(tried)} of {attempts} tried)")
