"""The `khepera` command: argument parsing, output and exit codes.

Each capability registers its subcommands on `app` from its own module; the work itself is in
`controller.experiments` (sessions, rigs, runs, the demo) and below. The modules keep heavy
libraries (the simulator, torch, matplotlib) out of their top level, so `khepera doctor` or a
hardware `khepera run --port` start (and exit) without loading what they do not use. Errors and
exit codes: `controller.cli.app`.
"""

# Subcommand modules register on import: khepera sim, conformance, doctor, rl, arena, config,
# efsm, run (and replay), plan, demo, view, sweep.
from controller.cli import (  # noqa: F401
    arena,
    config,
    conformance,
    demo,
    doctor,
    efsm,
    plan,
    reproduce,
    rl,
    run,
    sim,
    sweep,
    view,
)
from controller.cli.app import app

__all__ = ["app"]
