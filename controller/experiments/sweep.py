"""Parameter sweeps (`khepera sweep rl|efsm`): a grid of settings × seeds, each (cell, seed) run a
Ray task, every finished run kept so that a rerun does only what is missing.

- `parse_grid` / `parse_seeds` read `--grid KEY=V1,V2,…` and `--seeds 0-9`; `make_spec` checks
  every value and every combination (`controller.experiments.sweep_runs`) before any work.
- `run_sweep` starts (or joins, with `address`) Ray, submits the runs not yet in
  `DIR/runs/`, and writes each result there as it arrives (one small JSON file per run, written
  atomically, named by a hash of its kind, settings and seed): a crash, `kill` or Ctrl-C loses
  no finished run, and a rerun with the same arguments skips them. Then the table and figures
  (`controller.experiments.sweep_table`).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import signal
import socket
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from controller.experiments.errors import InputError
from controller.experiments.sweep_runs import KINDS, Runner, check_cell, check_value, run_one
from protocol.errors import KheperaError

RUN_FORMAT, RUN_VERSION = "khepera-sweep-run", 1
CONNECT_S = 5.0  # to reach a cluster's head at --address
WAIT_S = 0.5  # how often the driver looks up from Ray for a signal
MAX_RUNS = 100_000  # a typo such as 0-99999999 is refused before anything is submitted


class SweepError(InputError):
    """A `--grid`, `--set` or `--seeds` argument that cannot be swept (named in the message)."""


class RayUnreachable(KheperaError, RuntimeError):
    """No Ray cluster answers at `--address` (a failed run, exit 1, not bad input)."""


@dataclass(frozen=True)
class Spec:
    kind: str
    grid: dict[str, list[Any]]  # key → values, in the order given
    seeds: list[int]
    fixed: dict[str, Any]  # --set and --steps: the same in every cell

    def cells(self) -> list[dict[str, Any]]:
        keys = list(self.grid)
        return [dict(zip(keys, combo, strict=True))
                for combo in itertools.product(*(self.grid[k] for k in keys))]

    def params(self, cell: dict[str, Any]) -> dict[str, Any]:
        return {**self.fixed, **cell}


def split_values(text: str) -> list[str]:
    """Comma-separated values, commas inside [] or {} kept (`collision_sensors=[0,5],[1,4]`)."""
    out, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            out.append(text[start:i])
            start = i + 1
    out.append(text[start:])
    return [v.strip() for v in out]


def parse_grid(items: Sequence[str]) -> dict[str, list[str]]:
    """`KEY=V1,V2,…` per item → {KEY: [text, …]}; values are checked by `make_spec`."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, rest = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise SweepError(f"--grid {item!r}: expected KEY=V1,V2,...")
        if key in grid:
            raise SweepError(f"--grid {key}: given twice")
        values = split_values(rest)
        if any(not v for v in values):
            raise SweepError(f"--grid {item!r}: empty value")
        if len(set(values)) != len(values):
            raise SweepError(f"--grid {key}: a value is repeated in {rest!r}")
        grid[key] = values
    return grid


def parse_seeds(text: str) -> list[int]:
    """`0-9`, `3`, `0,2,5` or `0-4,8` → the sorted seeds; non-negative, each at most once."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, dash, hi = part.strip().partition("-")
        try:
            first, last = int(lo), int(hi) if dash else int(lo)
        except ValueError:
            raise SweepError(f"--seeds {text!r}: {part.strip()!r} is not N or N-M "
                             "(non-negative integers)") from None
        if first < 0 or last < first:
            raise SweepError(f"--seeds {text!r}: range {part.strip()!r} is empty or negative")
        if last - first >= MAX_RUNS:
            raise SweepError(f"--seeds {text!r}: more than {MAX_RUNS} seeds")
        seeds.extend(range(first, last + 1))
    if len(set(seeds)) != len(seeds):
        raise SweepError(f"--seeds {text!r}: a seed is given twice")
    return sorted(seeds)


def make_spec(kind: str, grid: Sequence[str], seeds: str,
              settings: Sequence[str] = ()) -> Spec:
    """The sweep, every value and every cell checked; `settings` are `--set KEY=VALUE`."""
    if kind not in KINDS:
        raise SweepError(f"sweep {kind!r}: expected one of {', '.join(KINDS)}")
    texts = parse_grid(grid)
    if not texts:
        raise SweepError("give at least one --grid KEY=V1,V2,...")
    fixed: dict[str, Any] = {}
    for item in settings:
        key, sep, text = item.partition("=")
        if not sep:
            raise SweepError(f"--set {item!r}: expected KEY=VALUE")
        fixed[key] = _checked(kind, key, text, "--set")
    typed = {key: [_checked(kind, key, v, "--grid") for v in values]
             for key, values in texts.items()}
    # The run-level defaults are written out, so that each run's record says what it ran
    # (RLConfig's defaults are the code's, as in `khepera rl train`).
    defaults = KINDS[kind]().model_dump()
    spec = Spec(kind, typed, parse_seeds(seeds), {k: v for k, v in {**defaults, **fixed}.items()
                                                  if k not in typed})
    if len(spec.cells()) * len(spec.seeds) > MAX_RUNS:
        raise SweepError(f"the sweep has more than {MAX_RUNS} runs")
    for cell in spec.cells():
        try:
            check_cell(kind, spec.params(cell))
        except KheperaError as exc:
            raise SweepError(f"--grid cell {_label(cell)}: {exc}") from None
    return spec


def _checked(kind: str, key: str, text: str, option: str) -> Any:
    try:
        return check_value(kind, key, text)
    except KheperaError as exc:  # also an arena that does not load
        raise SweepError(f"{option} {key}={text}: {exc}") from None


def _label(cell: dict[str, Any]) -> str:
    return " ".join(f"{k}={json.dumps(v, separators=(',', ':'))}" for k, v in cell.items())


def run_key(kind: str, params: dict[str, Any], seed: int) -> str:
    """The file name of one run: equal arguments give equal names, whatever their order."""
    text = json.dumps({"kind": kind, "params": params, "seed": seed}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def finished_runs(out: Path, spec: Spec) -> dict[str, dict[str, Any]]:
    """The records in `out/runs/` that belong to `spec`, by run key (others are left alone)."""
    wanted = {run_key(spec.kind, spec.params(c), s) for c in spec.cells() for s in spec.seeds}
    found: dict[str, dict[str, Any]] = {}
    for key in wanted:
        path = out / "runs" / f"{key}.json"
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue  # absent (or, written atomically, never half there): run it
        if record.get("format") == RUN_FORMAT and record.get("version") == RUN_VERSION:
            found[key] = record
    return found


@dataclass
class Outcome:
    submitted: list[str] = field(default_factory=list)  # run keys sent to Ray this time
    skipped: int = 0  # found finished in out/runs/
    failed: list[str] = field(default_factory=list)  # one line (or a traceback) per failure
    table: dict[str, Any] = field(default_factory=dict)


Progress = Callable[[int, int, str], None]  # (done, total, what just finished)


def run_sweep(spec: Spec, out: Path, address: str | None = None, num_cpus: int | None = None,
              progress: Progress | None = None, runner: Runner | None = None) -> Outcome:
    """Run what is missing of `spec` on Ray, keep each result in `out/runs/`, then write the
    table and figures. `runner(kind, params, seed) -> metrics` replaces the real runs (tests).
    An interrupt (Ctrl-C, or a signal raised as an exception) writes the table of what is
    finished and propagates: a local Ray stops with its workers; on a cluster the runs not
    yet finished are cancelled."""
    from controller.experiments.sweep_table import write_table
    from controller.files import write_json_atomic

    (out / "runs").mkdir(parents=True, exist_ok=True)
    done = finished_runs(out, spec)
    todo = [(c, s) for c in spec.cells() for s in spec.seeds
            if run_key(spec.kind, spec.params(c), s) not in done]
    outcome = Outcome(skipped=len(done))
    total = len(done) + len(todo)
    if progress is not None:
        progress(len(done), total, f"{len(done)} finished before, {len(todo)} to run")
    try:
        if todo:
            with ray_session(address, num_cpus) as ray:
                task = ray.remote(num_cpus=1, max_retries=0)(run_one)
                pending = {task.remote(spec.kind, spec.params(c), s, runner): (c, s)
                           for c, s in todo}
                outcome.submitted = [run_key(spec.kind, spec.params(c), s) for c, s in todo]
                try:
                    while pending:
                        # a timeout, so that Ctrl-C is seen within a second, not at the
                        # next run's end
                        ready, _ = ray.wait(list(pending), num_returns=1, timeout=WAIT_S)
                        if not ready:
                            continue
                        cell, seed = pending.pop(ready[0])
                        what = f"{_label(cell)} seed {seed}"
                        try:
                            result = ray.get(ready[0])
                        except ray.exceptions.RayTaskError as exc:  # a bug: keep its traceback
                            result = {"error": str(exc)}
                        if "error" in result:  # an expected failure is one line
                            outcome.failed.append(f"{what}: {result['error']}")
                            if progress is not None:
                                progress(len(done), total, f"{what} failed (see the end)")
                            continue
                        key = run_key(spec.kind, spec.params(cell), seed)
                        record = {"format": RUN_FORMAT, "version": RUN_VERSION,
                                  "kind": spec.kind, "params": spec.params(cell), "cell": cell,
                                  "seed": seed, **result, "finished": time.time()}
                        write_json_atomic(out / "runs" / f"{key}.json", record)
                        done[key] = record
                        if progress is not None:
                            progress(len(done), total, f"{what} ({result['seconds']:.1f} s)")
                except BaseException:
                    # A local Ray's workers end with it (`ray_session`); a cluster's queued
                    # runs are cancelled. Never `force`, and never a task that is already
                    # done: Ray 2.6x's driver aborts on cancelling a task as it completes
                    # ("Tried to complete task that was not pending", task_manager.cc), and
                    # that took a whole test session down with it.
                    if address is not None:
                        _, waiting = ray.wait(list(pending), num_returns=len(pending),
                                              timeout=0)
                        for ref in waiting:
                            ray.cancel(ref)
                    raise
    finally:
        outcome.table = write_table(out, spec, list(done.values()))
    return outcome


@contextmanager
def ray_session(address: str | None, num_cpus: int | None) -> Iterator[Any]:
    """Ray, started locally (`num_cpus` CPUs, all when None) or joined at `address`; left as
    found (a Ray already initialised by the caller, e.g. a test, is used and kept)."""
    try:
        import ray
    except ImportError:
        raise SweepError("khepera sweep needs Ray: pip install 'khepera-maps[sweep]'") from None
    if ray.is_initialized():
        yield ray
        return
    if address is not None and num_cpus is not None:
        raise SweepError("--num-cpus is for a local Ray; a cluster at --address has its own")
    if address is not None:
        _check_reachable(address)
    # Ray's core replaces the process's SIGTERM handler with one that aborts (exit 134, no
    # table): the caller's handlers are put back once it has started.
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        # "local": a new Ray of our own, never one found running on this machine by chance
        ray.init(address=address or "local", num_cpus=num_cpus, include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
    except ConnectionError as exc:
        raise RayUnreachable(f"--address {address}: {exc}") from None
    except BaseException:  # e.g. Ctrl-C while the local Ray starts: stop what has started
        ray.shutdown()
        raise
    finally:
        for sig, handler in handlers.items():
            if handler is not None:
                signal.signal(sig, handler)
    try:
        yield ray
    finally:
        ray.shutdown()


def _check_reachable(address: str) -> None:
    """A HOST:PORT that nothing answers on fails in seconds (Ray itself retries for minutes);
    `auto` and `ray://…` are left to Ray."""
    host, sep, port = address.rpartition(":")
    if not sep or "://" in address or not port.isdigit():
        return
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_S).close()
    except OSError as exc:
        raise RayUnreachable(f"--address {address}: no Ray head answers there "
                             f"({exc.strerror or exc})") from None
