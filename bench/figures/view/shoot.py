"""Screenshots of the live view (headless Debian Chromium through Playwright), for the record.

    .venv/bin/python bench/figures/view/shoot.py --model report/model.pt

Runs the real commands with `--view` and photographs their page: `wall-follow.png` is
`khepera run --sim default --behaviour wall-follow` after `--wall-seconds` at 4× real time,
`plan.png` is `khepera plan --sim efsm --execute` at 4× real time, the last picture taken while
the run was still live (its page closes with it); with `--rl-model`, `rl.png` is `khepera run
--behaviour rl --sim e2` after `--wall-seconds`.
"""

from __future__ import annotations

import argparse
import asyncio
import shutil
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
SIZE = {"width": 1060, "height": 980}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def open_page(browser: Any, port: int, speed: str) -> Any:
    page = await browser.new_page(viewport=SIZE)
    for _ in range(200):
        try:
            await page.goto(f"http://127.0.0.1:{port}/")
            break
        except Exception:
            await asyncio.sleep(0.2)
    await page.wait_for_selector("#controls:not([hidden])")
    await page.select_option("#speed", speed)
    return page


async def shoot(browser: Any, command: list[str], out: Path, seconds: float) -> None:
    """Run `command --view`, photograph its page until it ends or `seconds` pass; keep the last
    picture taken while the page was live."""
    port = free_port()
    process = subprocess.Popen([sys.executable, "-m", "controller.cli", *command, "--view",
                                f"127.0.0.1:{port}"], stdout=subprocess.DEVNULL)
    try:
        page = await open_page(browser, port, "4")
        last = None
        loop = asyncio.get_running_loop()
        give_up = loop.time() + seconds
        while process.poll() is None and loop.time() < give_up:
            shot = await page.screenshot()
            live = await page.evaluate("() => document.getElementById('view').dataset.connected")
            if live == "1" and process.poll() is None:
                last = shot
            await asyncio.sleep(0.5)
        if last is not None:
            out.write_bytes(last)
            print(f"wrote {out}")
    finally:
        process.terminate()
        process.wait(10)


async def main() -> None:
    from playwright.async_api import async_playwright

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True, help="an EFSM model file")
    parser.add_argument("--wall-seconds", type=float, default=30.0)
    parser.add_argument("--plan-seconds", type=float, default=400.0)
    parser.add_argument("--rl-model", type=Path, help="also rl.png: `khepera run --behaviour "
                        "rl` on e2 with this model (`khepera rl train --arena e2 ...`)")
    args = parser.parse_args()
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    async with async_playwright() as p:
        browser = await p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        try:
            await shoot(browser, ["run", "--sim", "default", "--behaviour", "wall-follow",
                                  "--no-status"], HERE / "wall-follow.png", args.wall_seconds)
            await shoot(browser, ["plan", "--model", str(args.model), "--sim", "efsm",
                                  "--execute"], HERE / "plan.png", args.plan_seconds)
            if args.rl_model is not None:
                await shoot(browser, ["run", "--behaviour", "rl", "--model",
                                      str(args.rl_model), "--sim", "e2", "--no-status"],
                            HERE / "rl.png", args.wall_seconds)
        finally:
            await browser.close()


if __name__ == "__main__":
    asyncio.run(main())
