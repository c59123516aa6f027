"""docs/protocol.md cannot drift from the code: its command table is the one rendered here from
`protocol.commands.COMMANDS`, and the limits it quotes are the code's."""

from __future__ import annotations

import re
from pathlib import Path

from protocol.commands import COMMANDS, INT32_MAX, INT32_MIN, CommandSpec, Field, Kind
from protocol.framing import MAX_LINE

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
START, END = "<!-- command-table:start -->", "<!-- command-table:end -->"


def show(field: Field) -> str:
    if field.kind is Kind.TEXT:
        return f"{field.name} (text)"
    if (field.lo, field.hi) == (INT32_MIN, INT32_MAX):
        return f"{field.name} (int32)"
    return f"{field.name} {field.lo}..{field.hi}"


def show_all(fields: tuple[Field, ...]) -> str:
    """Fields joined by commas; a run such as prox0..prox7 of one range is written once."""
    names = [f.name for f in fields]
    stem = re.fullmatch(r"([a-z_]+?)0", names[0]) if names else None
    if stem and len(fields) > 2 and names == [f"{stem[1]}{i}" for i in range(len(fields))] \
            and len({(f.lo, f.hi, f.kind) for f in fields}) == 1:
        return f"{names[0]}..{names[-1]} {fields[0].lo}..{fields[0].hi}"
    return ", ".join(map(show, fields)) or "—"


def row(spec: CommandSpec) -> str:
    more = ", …" if spec.variadic else ""
    names = [f.name for f in spec.reply]
    if len(names) > 2 and show_all(spec.reply).startswith(f"{names[0]}..{names[-1]}"):
        names = [names[0], "…", names[-1]]
    reply = ",".join([spec.reply_letter, *names]) + (",…" if spec.variadic else "")
    return (f"| {spec.letter} | {show_all(spec.args)}{more} | `{reply}` | "
            f"{show_all(spec.reply)} | {spec.doc} |")


def table() -> str:
    return "\n".join(["| cmd | arguments | reply | reply fields | meaning |",
                      "|---|---|---|---|---|", *map(row, COMMANDS.values())])


def test_the_documented_command_table_is_the_code_s() -> None:
    text = DOC.read_text()
    assert START in text and END in text, f"{DOC} lost its table markers"
    documented = text.split(START, 1)[1].split(END, 1)[0].strip()
    assert documented == table(), f"regenerate the table in {DOC}:\n{table()}"


def test_every_command_is_documented_once() -> None:
    documented = DOC.read_text().split(START, 1)[1].split(END, 1)[0]
    letters = re.findall(r"^\| ([A-Z]) \|", documented, flags=re.MULTILINE)
    assert sorted(letters) == sorted(COMMANDS)


def test_the_quoted_limits_are_the_code_s() -> None:
    from drivers.serial import BITS_PER_CHAR
    from sim_backend import links

    text = DOC.read_text()
    assert f"more than {MAX_LINE} characters" in text
    assert f"{BITS_PER_CHAR} bit times" in text
    assert f"{links.MAX_BACKLOG // 1024} KiB" in text
    assert f"{links.OUTPUT_HIGH // 1024} KiB" in text
    assert f"{links.INPUT_HIGH // 1024} KiB" in text
    assert f"{links.TURN_LINES} lines" in text
