"""The one `khepera` Typer app and the one logging set-up; subcommand modules register on it."""

from __future__ import annotations

import logging

import typer

app = typer.Typer(
    name="khepera",
    help="Drive a Khepera robot or its simulator, learn reactive behaviour and internal maps.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def main(
    verbose: bool = typer.Option(False, "--verbose", "-v", help="Log debug messages."),
) -> None:
    setup_logging(logging.DEBUG if verbose else logging.INFO)


def setup_logging(level: int = logging.INFO) -> None:
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
        force=True,
    )
