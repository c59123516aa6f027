"""Does watching cost the control loop? Missed deadlines with and without open pages.

A wall-follow loop drives `khepera sim` over its pty (paced at `--baud`), on wall-clock time,
in the same process and event loop as the live view's server; headless Chromium pages
(Debian's /usr/bin/chromium, one process per page) watch it. Per condition (no view; the view
served, no page; 1 page; 4 pages) it prints the loop's missed deadlines, the step-interval
error (p50, p99, max) and the snapshots each page received per second, then one JSON line.

    .venv/bin/python bench/view.py [--seconds 20] [--period 0.05] [--baud 38400]
                                   [--nice-browser] [--only "no view" "4 pages"]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import _bench
import numpy as np

from controller.behaviours import make_behaviour
from controller.experiments.emulator import start_emulator
from controller.loop import ControlLoop, LoopSummary, StepRecord
from controller.view.live import LiveView
from drivers.serial import SerialRobot

CONDITIONS = (("no view", None), ("view, no page", 0), ("1 page", 1), ("4 pages", 4))


class Times:
    """Wall time of every step."""

    def __init__(self) -> None:
        self.t: list[float] = []

    def on_step(self, record: StepRecord) -> None:
        self.t.append(time.monotonic())

    def on_end(self, summary: LoopSummary) -> None:
        return None


async def condition(link: str, baud: int, period: float, seconds: float, pages: int | None,
                    chromium: str) -> dict[str, Any]:
    robot = SerialRobot(link, baud=baud)
    times = Times()
    loop = ControlLoop(robot, make_behaviour("wall-follow", robot.model), period=period,
                       observers=[times])
    browsers: list[subprocess.Popen[bytes]] = []
    view = None
    folder = Path(tempfile.mkdtemp())
    if pages is not None:
        view = LiveView.for_loop("127.0.0.1:0", loop, None, "bench", announce=lambda s: None)
        await view.__aenter__()
        # Each page is its own headless Chromium, another program as a user's browser is;
        # nothing of it runs in the loop's process.
        for i in range(pages):
            browsers.append(subprocess.Popen(
                [chromium, "--headless=new", "--no-sandbox", "--disable-gpu",
                 f"--user-data-dir={folder / str(i)}", view.server.url],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        for _ in range(600):
            if view.hub.clients == pages:
                break
            await asyncio.sleep(0.1)
        else:
            raise RuntimeError(f"only {view.hub.clients} of {pages} pages connected")
    try:
        sent0 = view.hub.sent if view else 0
        cpu0, wall0 = time.process_time(), time.monotonic()
        summary = await loop.run(duration=seconds)
        cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
        sent = (view.hub.sent - sent0) if view else 0
    finally:
        for browser in browsers:
            browser.terminate()
        for browser in browsers:
            browser.wait(10)
        if view is not None:
            await view.__aexit__(None, None, None)
        shutil.rmtree(folder, ignore_errors=True)
    err = np.diff(np.array(times.t)) - period
    return {"steps": summary.steps, "missed": summary.missed_deadlines,
            "p50_ms": round(float(np.percentile(err, 50)) * 1000, 2),
            "p99_ms": round(float(np.percentile(err, 99)) * 1000, 2),
            "max_ms": round(float(err.max()) * 1000, 2),
            "updates_per_page_s": round(sent / max(1, pages or 0) / summary.elapsed_s, 1)
            if pages else None,
            "loop_process_cpu": round(cpu, 3), "load_1min": round(os.getloadavg()[0], 2)}


async def run_all(link: str, args: argparse.Namespace) -> dict[str, Any]:
    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    if args.nice_browser:
        # the browser at the lowest CPU priority, as if the page were on another machine
        wrapper = Path(tempfile.mkdtemp()) / "chromium"
        wrapper.write_text(f'#!/bin/sh\nexec nice -n 19 {chromium} "$@"\n')
        wrapper.chmod(0o755)
        chromium = str(wrapper)
    results: dict[str, Any] = {}
    for name, pages in CONDITIONS:
        if args.only and name not in args.only:
            continue
        results[name] = r = await condition(link, args.baud, args.period, args.seconds,
                                            pages, chromium)
        rate = "" if r["updates_per_page_s"] is None else f"{r['updates_per_page_s']:7.1f}/s"
        print(f"{name:>14} {r['steps']:6d} {r['missed']:6d} {r['p50_ms']:7.2f}ms "
              f"{r['p99_ms']:7.2f}ms {r['max_ms']:7.2f}ms {rate:>9} "
              f"{100 * r['loop_process_cpu']:6.1f}% {r['load_1min']:6.2f}", flush=True)
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="per condition")
    parser.add_argument("--period", type=float, default=0.05, help="control period, s")
    parser.add_argument("--baud", type=int, default=38400)
    parser.add_argument("--nice-browser", action="store_true",
                        help="run Chromium under nice -n 19")
    parser.add_argument("--only", nargs="*", help="conditions to run (by name)")
    args = parser.parse_args()
    print(f"machine: {_bench.machine()}")
    print(f"loop: wall-follow over a khepera sim pty at {args.baud} baud, period "
          f"{args.period * 1000:g} ms, {args.seconds:g} s per condition; pages: headless "
          f"Chromium{' under nice -n 19' if args.nice_browser else ''}")
    print(f"{'condition':>14} {'steps':>6} {'missed':>6} {'p50 err':>9} {'p99 err':>9} "
          f"{'max err':>9} {'per page':>9} {'cpu':>7} {'load':>6}")
    print("(per page: snapshots each page received a second, at most one per step and 30/s; "
          "cpu: the loop's process, view included; load: the machine's 1-minute average)")
    with tempfile.TemporaryDirectory() as tmp:
        emu = start_emulator(Path(tmp), "--baud", str(args.baud), "--arena", "default",
                             name="khepera-bench")
        try:
            results = asyncio.run(run_all(emu.link, args))
        finally:
            emu.stop()
    print(json.dumps({"bench": "view", "period_s": args.period, "baud": args.baud,
                      "nice_browser": args.nice_browser,
                      "seconds": args.seconds, "conditions": results}))


if __name__ == "__main__":
    main()
