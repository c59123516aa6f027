"""Composition root: the only place that chooses which drivers to build.

Each capability registers its subcommands on `app` from its own module; import it here.
"""

from controller.cli.app import app

# --- subcommand modules (one line each) -----------------------------------------------
# --- end of subcommand modules -----------------------------------------------------------

__all__ = ["app"]
