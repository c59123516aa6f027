"""`khepera run`: a behaviour on the simulator or a robot; `khepera replay`: plot a recording.

`--record FILE` refuses a file that exists (a recording is evidence of a run; losing one to a
repeated command line is worse than retyping it) unless `--force` is given; with `--force` the
summary says the file was replaced.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.live import Live
from rich.markup import escape
from rich.text import Text

from controller import signals
from controller.behaviours import CAMERA_BEHAVIOURS, make_behaviour
from controller.cli.app import EXIT_FAILURE, EXIT_INTERRUPTED, app, run_async
from controller.config import MODEL_BEHAVIOURS, KheperaSettings, load_settings_with_sources
from controller.experiments.errors import InputError
from controller.experiments.rigs import Rig, build_rig
from controller.features import Odometry
from controller.loop import ControlLoop, LoopSummary, StepObserver, StepRecord
from controller.recording import RecordingError, RecordingWriter, load_recording, replay_robot
from controller.telemetry import Telemetry, TelemetryConfig
from drivers.base import CameraError, RobotError
from drivers.replay import ReplayCamera
from protocol.files import check_output_path

err = Console(stderr=True, highlight=False)


class StatusLine:
    """The live one-line status, refreshed at most `hz` times per wall-clock second."""

    def __init__(self, live: Live | None, hz: float = 4.0) -> None:
        self.live, self.period, self._next = live, 1.0 / hz, 0.0

    def on_step(self, record: StepRecord) -> None:
        now = time.monotonic()
        if self.live is None or now < self._next:
            return
        self._next = now + self.period
        obs, cmd = record.obs, record.command
        self.live.update(Text(
            f"t {obs.time:7.1f}s #{obs.step:<6d} {record.behaviour}/{record.phase} "
            f"cmd {cmd.left:4d},{cmd.right:4d} {obs.distance_mm / 1000:6.2f}m "
            f"missed {record.missed}", no_wrap=True, overflow="ellipsis"))

    def on_end(self, summary: LoopSummary) -> None:
        return None


def summary_lines(summary: LoopSummary, rig: Rig, telemetry: Telemetry | None,
                  record: Path | None, replaced: bool = False) -> list[str]:
    lines = [f"steps: {summary.steps} ({summary.reason})",
             f"time: {summary.elapsed_s:.2f} s", f"distance: {summary.distance_mm / 1000:.3f} m "
             "(encoders)", f"missed deadlines: {summary.missed_deadlines}",
             f"failed steps: {summary.failed_steps}",
             f"motors stopped: {'yes' if summary.stopped_cleanly else 'NOT CONFIRMED'}"]
    if rig.world is not None:
        lines.append(f"collisions: {rig.world.collisions}")
    if telemetry is not None:
        lines.append(f"telemetry: {telemetry.published} published, {telemetry.dropped} dropped, "
                     f"{telemetry.rejected} commands rejected")
    if record is not None:
        lines.append(f"recording: {record}" + (" (replaced the file that was there)"
                                               if replaced else ""))
    return lines


async def _drive(loop: ControlLoop, rig: Rig, duration: float | None, steps: int | None,
                 telemetry: Telemetry | None, start_recording: Any,
                 view: Any = None) -> LoopSummary:
    # The drivers open before the loop does anything: a port or camera that is not there is one
    # error, with no stop sent to a port that never opened and no recording begun.
    async with view or contextlib.nullcontext(), rig.opened():
        start_recording()
        if telemetry is None:
            return await loop.run(duration=duration, steps=steps)
        async with telemetry:
            return await loop.run(duration=duration, steps=steps)


@app.command()
def run(
    config: Annotated[Path | None, typer.Option("--config", help="TOML settings file (see "
                      "deploy/khepera.toml); CLI options > KHEPERA_* env > file.")] = None,
    behaviour: Annotated[str | None, typer.Option("--behaviour", "-b", help="Behaviour name: "
                         "braitenberg, wall-follow, approach[-red|-green|-blue], find-another, "
                         "find-wall, idle, rl (with --model) [default: wall-follow].")] = None,
    model: Annotated[Path | None, typer.Option("--model", help="Trained model for "
                     "--behaviour rl (`khepera rl train --out`); sets models.rl.")] = None,
    sim: Annotated[str | None, typer.Option("--sim", help="Run in process on this arena.")] = None,
    port: Annotated[str | None, typer.Option("--port", help="Serial device, pty or pyserial URL "
                    "(socket://host:port).")] = None,
    camera: Annotated[str | None, typer.Option("--camera", help="Camera URL or V4L2 index "
                      "(with --port).")] = None,
    duration: Annotated[float | None, typer.Option("--duration", min=0.0, help="Seconds to run "
                        "(on the loop's clock); default: until Ctrl-C.")] = None,
    steps: Annotated[int | None, typer.Option("--steps", min=0, help="Steps to run.")] = None,
    record: Annotated[Path | None, typer.Option("--record", help="Write a recording here "
                      "(strftime codes allowed); an existing file is refused unless --force.")
                      ] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing --record file.")
                     ] = False,
    frames: Annotated[bool, typer.Option("--frames", help="Also record camera frames.")] = False,
    mqtt: Annotated[str | None, typer.Option("--mqtt", help="mqtt://[user:pass@]host:port or "
                    "mqtts://… for telemetry and commands.")] = None,
    robot_id: Annotated[str | None, typer.Option("--robot-id", help="MQTT topic prefix "
                        "khepera/<id>/ [default: khepera].")] = None,
    ca_file: Annotated[Path | None, typer.Option("--mqtt-ca", help="CA file for TLS.")] = None,
    mqtt_insecure: Annotated[bool | None, typer.Option("--mqtt-insecure/--mqtt-verify-host",
                             help="Do not check the broker's host name (self-signed test "
                             "brokers) [default: verify].")] = None,
    rate: Annotated[float | None, typer.Option("--telemetry-hz", help="Telemetry rate "
                    "[default: 5].")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the simulated world.")] = 0,
    robot: Annotated[str | None, typer.Option("--robot", help="Robot preset or JSON file "
                     "(default: the arena's with --sim, else khepera2).")] = None,
    baud: Annotated[int | None, typer.Option("--baud", help="Serial baud rate "
                    "[default: 38400].")] = None,
    period: Annotated[float | None, typer.Option("--period", help="Control period "
                      "in s (default: the robot model's).")] = None,
    reconnect: Annotated[float | None, typer.Option("--reconnect", help="If the port vanishes, "
                         "wait up to this many seconds for it to come back and carry on "
                         "(default: stop with an error).")] = None,
    status: Annotated[bool, typer.Option("--status/--no-status", help="Live status line.")] = True,
    view: Annotated[str | None, typer.Option("--view", help="Serve a live web view on "
                    "HOST:PORT (e.g. 127.0.0.1:8080); with --sim it runs in real time, "
                    "paused, stepped and sped up from the page.")] = None,
) -> None:
    """Run a behaviour until --duration/--steps or Ctrl-C; the motors stop on every exit."""
    # Every option the settings cover is None unless given, so the file and the environment
    # are not silently beaten by a default; the defaults live in KheperaSettings alone.
    overrides: dict[str, object] = {
        "behaviour": behaviour, "models.rl": model, "port": port, "camera": camera,
        "record": record, "mqtt.url": mqtt, "robot_id": robot_id, "mqtt.ca_file": ca_file,
        "mqtt.tls_insecure": mqtt_insecure, "mqtt.rate_hz": rate, "robot": robot, "baud": baud,
        "control_period_s": period, "reconnect_s": reconnect}
    if sim is not None and port is not None:
        raise InputError("give exactly one of --sim ARENA or --port URL")
    settings, sources = load_settings_with_sources(config, overrides)
    name = settings.behaviour
    telemetry_url = settings.mqtt.url
    rig = build_rig(sim, settings, "robot" in sources, seed, want_camera=name in
                    CAMERA_BEHAVIOURS or frames or telemetry_url is not None
                    or view is not None)
    try:
        chosen = make_behaviour(name, rig.robot.model, model_files(settings))
    except ValueError as exc:
        raise InputError(str(exc)) from None
    if name in CAMERA_BEHAVIOURS and rig.camera is None:
        raise InputError(f"behaviour {name!r} needs a camera (--camera URL)")
    observers: list[StepObserver] = []
    period_s = settings.control_period_s or rig.robot.model.control_period_s
    record_path = settings.record_path()
    replaced = record_path is not None and record_path.exists()
    if record_path is not None:
        if record_path.is_dir() or (replaced and not force):
            raise InputError(f"--record {record_path}: " + (
                "is a folder" if record_path.is_dir() else "exists; --force replaces it"))
        record_path.parent.mkdir(parents=True, exist_ok=True)
    telemetry = None
    loop = ControlLoop(rig.robot, chosen, camera=rig.camera, period=period_s, observers=observers,
                       reconnect_s=settings.reconnect_s, open_drivers=False,
                       max_failed_steps=settings.max_failed_steps, features=rig.features)
    if telemetry_url is not None:
        try:
            telemetry_config = TelemetryConfig.from_url(telemetry_url,
                                                        **settings.telemetry_options())
        except ValueError as exc:
            raise InputError(str(exc)) from None
        telemetry = Telemetry(telemetry_config, loop, model_files=model_files(settings))
        observers.append(telemetry)
    live = Live(Text("starting…"), console=err, refresh_per_second=4, transient=True) \
        if status and err.is_terminal else None
    observers.append(StatusLine(live))

    def start_recording() -> None:
        if record_path is None:
            return
        meta = {"behaviour": name, "source": rig.source, "seed": seed, "argv": sys.argv[1:],
                "config": str(config) if config else None}
        try:
            observers.insert(0, RecordingWriter(record_path, rig.robot.model, period_s,
                                                frames=frames, meta=meta))
        except (OSError, RecordingError) as exc:
            raise InputError(f"cannot record to {record_path}: {exc}") from None

    loop.observers = observers
    live_view = None
    if view is not None:
        from controller.view.live import LiveView
        live_view = LiveView.for_loop(view, loop, rig.world, rig.source)
    code = 0
    try:
        if live is not None:
            live.start()
        run_async(_drive(loop, rig, duration, steps, telemetry, start_recording, live_view),
                  on_signal=signals.graceful(loop))
    except signals.SignalExit as exc:  # SIGINT, SIGTERM, SIGHUP: the loop stopped the motors
        code = exc.exit_code
    except KeyboardInterrupt:
        code = EXIT_INTERRUPTED
    except (RobotError, CameraError, RecordingError) as exc:
        # Driver errors already name their port; say where only when they do not.
        text = str(exc) if rig.source in str(exc) else f"{rig.source}: {exc}"
        err.print(f"[red]error:[/red] {escape(text)}", soft_wrap=True)
        code = EXIT_FAILURE
    finally:
        if live is not None:
            live.stop()
    if loop.summary.reason != "not started":  # else the drivers never opened: nothing to sum up
        for line in summary_lines(loop.summary, rig, telemetry, record_path, replaced):
            err.print(line, soft_wrap=True, markup=False)
    if code:
        raise typer.Exit(code)


def model_files(settings: KheperaSettings) -> dict[str, str | Path | None]:
    """Trained-model files by learned behaviour name (`MODEL_BEHAVIOURS` maps to `models.*`)."""
    return {name: getattr(settings.models, entry) for name, entry in MODEL_BEHAVIOURS.items()}


@app.command()
def replay(
    file: Annotated[Path, typer.Argument(help="A recording written by `khepera run --record`.")],
    out: Annotated[Path, typer.Option("--out", help="PNG file to write.")] = Path("replay.png"),
    behaviour: Annotated[str | None, typer.Option("--behaviour", help="Also play the recording "
                         "through this behaviour and compare its commands.")] = None,
) -> None:
    """Plot a recording: trajectory from odometry, sensors and commands over time."""
    check_output_path(out)
    recording = load_recording(file)
    if recording.truncated:
        err.print(f"note: the last line of {file} was cut short; "
                  f"{len(recording.steps)} complete steps kept")
    if not recording.steps:
        raise InputError(f"{file} holds no steps")
    loop = None
    if behaviour is not None:  # checked before the plot, so a typo costs nothing
        if behaviour in CAMERA_BEHAVIOURS and not any(s.frame for s in recording.steps):
            raise InputError(f"behaviour {behaviour!r} needs camera frames and {file} has none "
                             "(record with --frames)")
        robot = replay_robot(recording)
        cam = ReplayCamera(robot) if behaviour in CAMERA_BEHAVIOURS else None
        loop = ControlLoop(robot, make_behaviour(behaviour, robot.model), camera=cam,
                           period=recording.header.period_s)
    plot_recording(recording.steps, recording.model, out, str(file))
    err.print(f"{len(recording.steps)} steps plotted to {out}")
    if loop is not None:
        run_async(loop.run(steps=len(robot)))
        sent = robot.commands[:len(recording.steps)]
        same = sum(tuple(s.cmd) == c for s, c in zip(recording.steps, sent, strict=True))
        err.print(f"replayed through {behaviour}: {same}/{len(sent)} commands as recorded")


def plot_recording(steps: list[Any], model: Any, out: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from controller.files import save_figure_atomic

    odometry = Odometry(model)
    xs, ys = [], []
    for s in steps:
        pose = odometry.update(tuple(s.enc))
        xs.append(pose.x)
        ys.append(pose.y)
    t = [s.t for s in steps]
    rows = 4 if any(s.camera for s in steps) else 3
    fig = plt.figure(figsize=(10, 3 * rows))
    ax = fig.add_subplot(rows, 2, (1, 3))
    ax.plot(xs, ys, lw=1)
    ax.plot(xs[:1], ys[:1], "go", label="start")
    ax.plot(xs[-1:], ys[-1:], "rs", label="end")
    ax.set(aspect="equal", xlabel="x mm", ylabel="y mm", title=f"odometry: {title}")
    ax.legend(loc="best", fontsize="small")
    ax = fig.add_subplot(rows, 2, (2, 4))
    for i in range(8):
        ax.plot(t, [s.prox[i] for s in steps], lw=0.8, label=f"IR {i}")
    ax.set(xlabel="t s", ylabel="proximity", title="proximity")
    ax.legend(loc="upper right", fontsize="x-small", ncol=2)
    ax = fig.add_subplot(rows, 1, 3)
    ax.plot(t, [s.cmd[0] for s in steps], label="left")
    ax.plot(t, [s.cmd[1] for s in steps], label="right")
    ax.set(xlabel="t s", ylabel="speed units", title="wheel commands")
    ax.legend(loc="upper right", fontsize="small")
    if rows == 4:
        ax = fig.add_subplot(rows, 1, 4)
        for colour in ("red", "green", "blue"):
            ax.plot(t, [s.camera[colour][0] if s.camera else math.nan for s in steps],
                    color=colour, label=colour)
        ax.set(xlabel="t s", ylabel="pixels", title="colour pixels")
    fig.tight_layout()
    try:
        save_figure_atomic(fig, out, dpi=80)
    finally:
        plt.close(fig)
