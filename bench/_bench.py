"""What every benchmark shares. Import it first: `import _bench  # noqa: F401` then the rest.

Run as `python bench/NAME.py`, this folder comes first on sys.path, where `bench/serial.py`
(the name the serial benchmark is known by) would shadow pyserial's `serial` package; importing
this module takes the folder off the path again.
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sim_backend.world import World

_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]


def machine() -> str:
    """One line naming the machine: platform, CPU model, cores, Python, date."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{platform.platform()}, {cpu}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M %Z')}")


def emit(line: dict[str, object], jsonl: Path | None) -> None:
    """Print one JSON line and, with `jsonl`, append it to that file (made with its folder)."""
    import json

    text = json.dumps(line)
    print(text, flush=True)
    if jsonl is not None:
        jsonl.parent.mkdir(parents=True, exist_ok=True)
        with jsonl.open("a") as f:
            f.write(text + "\n")


def wander(world: World, steps: int, camera: bool = True) -> None:
    """The simulator benchmarks' control step, `steps` times: a wandering drive, the 50 ms
    control period, every sensor read (the camera unless told otherwise)."""
    for i in range(steps):
        world.set_wheel_speeds(60 + 30 * math.sin(i / 9), 60 - 30 * math.cos(i / 7))
        world.step(0.05)
        world.proximity()
        world.ambient()
        world.encoders()
        world.measured_speed()
        world.colour_range()
        if camera:
            world.camera()


def mean_ci_cell(values: list[float]) -> str:
    """A table cell: the mean and its 95 % t-interval over seeds ("–" for none, the value
    alone for one)."""
    from controller.rl.stats import mean_ci95

    if not values:
        return "–"
    if len(values) == 1:
        return f"{values[0]:.3g}"
    s = mean_ci95(values)
    lo, hi = s["ci95"]  # type: ignore[misc]
    return f"{s['mean']:.3g} [{lo:.3g}, {hi:.3g}]"
