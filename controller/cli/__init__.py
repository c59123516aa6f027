"""Composition root: the only place that chooses which drivers to build.

Each capability registers its subcommands on `app` from its own module. The modules keep heavy
libraries (torch, matplotlib) out of their top level, so `khepera doctor` or `khepera run`
start (and exit) without loading what they do not use.
"""

# Subcommand modules register on import: khepera sim, conformance, doctor, rl, arena, config,
# efsm, run (and replay), plan, demo.
from controller.cli import (  # noqa: F401
    arena,
    config,
    conformance,
    demo,
    doctor,
    efsm,
    plan,
    rl,
    run,
    sim,
)
from controller.cli.app import app

__all__ = ["app"]
