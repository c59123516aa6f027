"""How old is the frame a controller gets from the emulator's MJPEG stream?

A publisher process serves `sim_backend.camera_stream.CameraStream` and publishes numbered
frames (the number drawn as 16 black/white blocks, which JPEG keeps) at `--rate` frames per
second — `khepera demo --via-serial` publishes 20 × speed = 160 per second. This process reads
the stream with `drivers.camera.OpenCVCamera` and grabs at the same rate, as the control loop
does. Both processes stamp with the same monotonic clock, so each grab's age (grab time minus
the publication time of the frame it got) and lag in frames (the newest frame published by
then minus the one got) are exact.

    python bench/camera_latency.py [--rate 160] [--seconds 20]

Prints the age and lag distribution, then one JSON line.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _bench
import numpy as np
import numpy.typing as npt

BITS = 16
W, H = 80, 60


def draw(seq: int) -> npt.NDArray[np.uint8]:
    """Frame `seq`: bit i of seq is block i (4 × 4 blocks of 20 × 15 px), white for 1."""
    img = np.zeros((H, W, 3), np.uint8)
    for i in range(BITS):
        if seq >> i & 1:
            r, c = divmod(i, 4)
            img[r * 15:(r + 1) * 15, c * 20:(c + 1) * 20] = 255
    return img


def read(img: npt.NDArray[np.uint8]) -> int:
    seq = 0
    for i in range(BITS):
        r, c = divmod(i, 4)
        if img[r * 15 + 3:(r + 1) * 15 - 3, c * 20 + 3:(c + 1) * 20 - 3].mean() > 127:
            seq |= 1 << i
    return seq


async def publish(rate: float, seconds: float, log: Path) -> None:
    from sim_backend.camera_stream import CameraStream

    stream = CameraStream("127.0.0.1", 0)
    await stream.start()
    print(stream.port, flush=True)
    stamps: list[float] = []
    t0 = time.monotonic()
    seq = 0
    while time.monotonic() - t0 < seconds + 3.0:
        stamps.append(time.monotonic())
        stream.publish(draw(seq))
        seq += 1
        await asyncio.sleep(max(0.0, t0 + seq / rate - time.monotonic()))
    await stream.close()
    log.write_text(json.dumps(stamps))


async def grab(url: str, rate: float, seconds: float) -> list[tuple[float, int]]:
    from drivers.camera import OpenCVCamera

    camera = OpenCVCamera(url)
    await camera.open()
    got: list[tuple[float, int]] = []
    t0 = time.monotonic()
    n = 0
    try:
        while time.monotonic() - t0 < seconds:
            frame = await camera.grab()
            got.append((time.monotonic(), read(frame)))
            n += 1
            await asyncio.sleep(max(0.0, t0 + n / rate - time.monotonic()))
    finally:
        await camera.close()
    return got


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rate", type=float, default=160.0)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--publish", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publish is not None:
        asyncio.run(publish(args.rate, args.seconds, args.publish))
        return
    print(_bench.machine())
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "stamps.json"
        pub = subprocess.Popen([sys.executable, __file__, "--rate", str(args.rate),
                                "--seconds", str(args.seconds), "--publish", str(log)],
                               stdout=subprocess.PIPE, text=True)
        assert pub.stdout is not None
        port = int(pub.stdout.readline())
        got = asyncio.run(grab(f"http://127.0.0.1:{port}/stream.mjpg", args.rate,
                               args.seconds))
        pub.wait(timeout=args.seconds + 30)
        stamps = np.array(json.loads(log.read_text()))
    t = np.array([g[0] for g in got])
    seq = np.array([g[1] for g in got])
    age_ms = (t - stamps[seq]) * 1000
    newest = np.searchsorted(stamps, t, side="right") - 1
    lag = newest - seq
    repeated = float(np.mean(seq[1:] == seq[:-1]))
    period_ms = 1000 / args.rate
    print(f"{len(got)} grabs at {args.rate:g}/s (period {period_ms:.2f} ms)")
    print(f"age of the frame got, ms: median {np.median(age_ms):.2f}  p90 "
          f"{np.percentile(age_ms, 90):.2f}  p99 {np.percentile(age_ms, 99):.2f}  max "
          f"{age_ms.max():.2f}")
    counts = np.bincount(np.clip(lag, 0, 9))
    print("lag in frames:", ", ".join(f"{k}{'+' if k == 9 else ''}: {c}"
                                      for k, c in enumerate(counts) if c))
    print(f"same frame as the grab before: {repeated:.3f}")
    print(json.dumps({"rate": args.rate, "grabs": len(got),
                      "age_ms_median": round(float(np.median(age_ms)), 2),
                      "age_ms_p90": round(float(np.percentile(age_ms, 90)), 2),
                      "lag_frames_mean": round(float(lag.mean()), 3),
                      "lag_frames_max": int(lag.max()), "repeated": round(repeated, 4)}))


if __name__ == "__main__":
    main()
