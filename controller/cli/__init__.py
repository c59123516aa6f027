"""Composition root: the only place that chooses which drivers to build.

Each capability registers its subcommands on `app` from its own module; import it here.
"""

from controller.cli.app import app

# --- subcommand modules (one line each) -----------------------------------------------
from controller.cli import conformance, sim  # noqa: F401  (khepera sim, conformance)
from controller.cli import doctor  # noqa: F401  (khepera doctor)
from controller.cli import rl  # noqa: F401  (khepera rl train|evaluate)
from controller.cli import arena  # noqa: F401  (khepera arena show|frame|list)
from controller.cli import config  # noqa: F401  (khepera config check)
from controller.cli import efsm  # noqa: F401  (khepera efsm synth|train|evaluate)
from controller.cli import run  # noqa: F401  (khepera run, replay)
from controller.cli import plan  # noqa: F401  (khepera plan)
from controller.cli import demo  # noqa: F401  (khepera demo)
# --- end of subcommand modules -----------------------------------------------------------

__all__ = ["app"]
