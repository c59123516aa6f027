"""`python -m controller.cli` runs the `khepera` command (tests start the emulator this way)."""

from controller.cli import app

app(prog_name="khepera")
