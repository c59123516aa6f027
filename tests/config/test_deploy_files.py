"""The udev rule and the systemd unit in deploy/ parse and say what the README promises."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
# One udev assignment or match: KEY or KEY{attr}, an operator, a double-quoted value.
UDEV_TOKEN = re.compile(r'\s*([A-Z_]+)(?:\{([^}]+)\})?\s*(==|!=|\+=|-=|:=|=)\s*"([^"]*)"\s*')


def udev_rules(text: str) -> list[dict[str, tuple[str, str]]]:
    """Each rule as {KEY or KEY{attr}: (operator, value)}; raises on anything unparsable."""
    rules = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        rule: dict[str, tuple[str, str]] = {}
        for part in line.split(","):
            match = UDEV_TOKEN.fullmatch(part)
            assert match, f"line {number}: cannot parse {part!r}"
            key, attr, op, value = match.groups()
            rule[f"{key}{{{attr}}}" if attr else key] = (op, value)
        rules.append(rule)
    return rules


def unit_sections(text: str) -> dict[str, dict[str, list[str]]]:
    """systemd unit syntax: [Section], Key=Value (keys may repeat), # and ; comments."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        if header := re.fullmatch(r"\[([A-Za-z]+)\]", line):
            current = sections.setdefault(header.group(1), {})
            continue
        key, sep, value = line.partition("=")
        assert current is not None and sep and re.fullmatch(r"[A-Za-z]+", key), \
            f"line {number}: not Key=Value inside a section: {raw!r}"
        current.setdefault(key, []).append(value)
    return sections


def test_udev_rule_names_ftdi_and_prolific_adapters_khepera() -> None:
    text = (DEPLOY / "99-khepera.rules").read_text()
    rules = udev_rules(text)
    ids = {(r["ATTRS{idVendor}"][1], r["ATTRS{idProduct}"][1]) for r in rules}
    assert {("0403", "6001"), ("067b", "2303")} <= ids  # FTDI FT232R, Prolific PL2303
    for rule in rules:
        assert rule["SUBSYSTEM"] == ("==", "tty")
        assert rule["ATTRS{idVendor}"][0] == rule["ATTRS{idProduct}"][0] == "=="
        assert rule["SYMLINK"] == ("+=", "khepera")
        assert rule["GROUP"] == ("=", "dialout")
        assert rule["MODE"] == ("=", "0660")
    assert "udevadm info" in text  # how to find your adapter's IDs


def test_unit_runs_khepera_from_the_config_and_restarts_on_failure() -> None:
    unit = unit_sections((DEPLOY / "khepera.service").read_text())
    service = unit["Service"]
    argv = shlex.split(service["ExecStart"][0])
    assert Path(argv[0]).name == "khepera" and Path(argv[0]).is_absolute()
    assert argv[1:] == ["run", "--config", "/etc/khepera/khepera.toml"]
    assert service["Restart"] == ["on-failure"]
    assert float(service["RestartSec"][0]) > 0
    assert service["KillSignal"] == ["SIGINT"]  # handled like Ctrl-C: motors stopped
    assert float(service["TimeoutStopSec"][0]) >= 5
    assert service["User"][0] not in ("", "root")
    assert "dialout" in service["SupplementaryGroups"][0].split()
    assert unit["Install"]["WantedBy"] == ["multi-user.target"]


def test_readme_walks_through_the_preflight_checks() -> None:
    readme = (DEPLOY / "README.md").read_text()
    for step in ("8N2", "99-khepera.rules", "khepera config check /etc/khepera/khepera.toml",
                 "khepera doctor --port /dev/khepera",
                 "khepera conformance --port /dev/khepera --baud 38400 --no-motion",
                 "--duration 10", "systemctl enable --now khepera"):
        assert step in readme, step
