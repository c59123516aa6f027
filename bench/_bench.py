"""What every benchmark shares. Import it first: `import _bench  # noqa: F401` then the rest.

Run as `python bench/NAME.py`, this folder comes first on sys.path, where `bench/serial.py`
(the name the serial benchmark is known by) would shadow pyserial's `serial` package; importing
this module takes the folder off the path again.
"""

from __future__ import annotations

import os
import platform
import sys
import time
from pathlib import Path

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
