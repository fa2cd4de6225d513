"""``rasauv bench daemon``: what one vehicle's daemon costs its computer, flying a mission in real time.

One ``rasauv emulate`` and one ``rasauv daemon`` as separate processes on
loopback, at the daemon's default rates (20 Hz ticks, telemetry at 2 Hz, the
ground-station streams' defaults), the paper's mission started at once
(``autostart`` with an epoch two seconds ahead): the vehicle assembles the
formation (LOITER) and flies the path (A).  After the daemon is READY, the
mission has started and ``warmup_s`` have passed, the daemon's CPU time is
read from ``/proc/<pid>/stat`` (utime + stime: every thread of the process,
Zenoh's included) at the start and the end of ``duration_s`` of wall time:
the share of one core is their difference over the wall time.  Its memory is
``VmRSS`` (and the peak, ``VmHWM``) of ``/proc/<pid>/status`` at the end.  The
daemon's own tick figures (mean and worst compute time, overruns) come from
the line it writes when it stops.  The emulator's share is shown beside it:
it stands in for the board, and is not part of the vehicle computer's load.

The target is at most 5 % of one core.  ``--profile`` runs the daemon under
cProfile and lists where its time goes (cProfile inflates Python-heavy code:
read the shares, not the total).

Wall-clock reads here are the measurement (the library itself reads none).
"""

from __future__ import annotations

import os
import pstats
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from autonomy.scenario import DEFAULT_SCENARIO_FILE

__all__ = ["TARGET_PERCENT", "DaemonBenchResult", "cpu_seconds", "memory_kb", "run_daemon_bench"]

TARGET_PERCENT = 5.0
"""The daemon's budget: at most 5 % of one core."""
_ROOT = Path(__file__).resolve().parents[2]
_STOP_LINE = re.compile(
    r"stopped \(SIGTERM\): (\d+) ticks, (\d+) overruns, tick mean ([\d.]+) ms max ([\d.]+) ms; (.*)$"
)


@dataclass(frozen=True)
class DaemonBenchResult:
    duration_s: float
    warmup_s: float
    estimator_hz: float
    cpu_percent_of_core: float
    cpu_user_s: float
    cpu_system_s: float
    rss_mb: float
    peak_rss_mb: float
    threads: int
    ticks: int
    overruns: int
    tick_mean_ms: float
    tick_max_ms: float
    links: str
    modes: list[str]
    emulator_cpu_percent_of_core: float
    profiled: bool
    hot_spots: list[dict[str, Any]]
    target_percent: float = TARGET_PERCENT

    @property
    def meets_target(self) -> bool:
        return self.cpu_percent_of_core <= self.target_percent

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "meets_target": self.meets_target}


def cpu_seconds(pid: int) -> tuple[float, float]:
    """(user, system) CPU seconds a process has used, all its threads: fields 14 and 15 of /proc/<pid>/stat."""
    text = Path(f"/proc/{pid}/stat").read_text()
    fields = text[text.rindex(")") + 2 :].split()  # the command name may hold spaces; it ends at the last ')'
    ticks = os.sysconf("SC_CLK_TCK")
    return int(fields[11]) / ticks, int(fields[12]) / ticks


def memory_kb(pid: int) -> dict[str, int]:
    """VmRSS, VmHWM (kB) and Threads of /proc/<pid>/status."""
    out: dict[str, int] = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM", "Threads"):
            out[key] = int(value.split()[0])
    return out


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _configs(directory: Path) -> tuple[Path, Path]:
    board, gcs, zenoh = _free_port(socket.SOCK_DGRAM), _free_port(socket.SOCK_DGRAM), _free_port(socket.SOCK_STREAM)
    epoch = (datetime.now(UTC) + timedelta(seconds=2)).replace(microsecond=0)
    emulate = directory / "emulate.toml"
    emulate.write_text(
        f'vehicle_id = 1\nscenario = "{DEFAULT_SCENARIO_FILE}"\n[board.mavlink]\nbind = "127.0.0.1:{board}"\n'
    )
    daemon = directory / "daemon.toml"
    daemon.write_text(
        f"""vehicle_id = 1
fleet = "bench{os.getpid()}"
fleet_ids = [1, 2, 3]
[board.mavlink]
peer = "127.0.0.1:{board}"
[gcs]
bind = "127.0.0.1:{gcs}"
[acoustic.zenoh]
listen = ["tcp/127.0.0.1:{zenoh}"]
[mission]
file = "{DEFAULT_SCENARIO_FILE}"
epoch_utc = {epoch.isoformat().replace("+00:00", "Z")}
autostart = true
[log]
directory = "log"
[state]
directory = "state"
"""
    )
    return emulate, daemon


def _wait_for(proc: subprocess.Popen[str], pattern: str, timeout_s: float, seen: list[str]) -> str:
    regex = re.compile(pattern)
    deadline = time.monotonic() + timeout_s
    assert proc.stderr is not None
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            break
        if select.select([proc.stderr], [], [], 0.2)[0]:
            line = proc.stderr.readline()
            seen.append(line.rstrip("\n"))
            if regex.search(line):
                return line
    tail = "\n".join(seen[-20:])
    raise RuntimeError(f"rasauv bench daemon: the daemon never said {pattern!r}; its last lines:\n{tail}")


_BREAKDOWN = (
    ("autonomy/daemon/run.py", "tick"),
    ("autonomy/daemon/run.py", "_fly"),
    ("autonomy/vehicle/loop.py", "tick"),
)
"""Where a tick's time goes: the callees of the daemon's tick, of its mission tick, and of the vehicle loop's."""


def _hot_spots(path: Path, floor_share: float = 0.01) -> list[dict[str, Any]]:
    """Each callee's time per tick under the daemon's tick, its mission part and the loop's tick (cProfile)."""
    stats = pstats.Stats(str(path))
    table: dict[Any, Any] = stats.stats  # type: ignore[attr-defined]  # pstats keeps its table untyped
    rows: list[dict[str, Any]] = []
    tick_s: float | None = None
    ticks = 1
    for file, name in _BREAKDOWN:
        parent = next((k for k in table if k[0].endswith(file) and k[2] == name), None)
        if parent is None:
            continue
        calls, parent_s = table[parent][1], table[parent][3]
        if tick_s is None:
            tick_s, ticks = parent_s, max(calls, 1)
        callees = [(k, v[4][parent][3]) for k, v in table.items() if parent in v[4]]
        for key, seconds in sorted(callees, key=lambda kv: kv[1], reverse=True):
            if seconds / (tick_s or 1.0) < floor_share:
                continue
            short = key[0].replace(str(_ROOT) + "/", "").replace(sys.prefix, "<venv>")
            rows.append(
                {
                    "under": f"{Path(file).stem}.{name}",
                    "function": f"{short}:{key[1]}({key[2]})",
                    "per_tick_ms": round(1e3 * seconds / ticks, 3),
                    "share_of_tick": round(seconds / (tick_s or 1.0), 3),
                }
            )
    return rows


def run_daemon_bench(duration_s: float = 40.0, warmup_s: float = 5.0, profile: bool = False) -> DaemonBenchResult:
    """Fly the paper's mission with one emulator and one daemon for ``warmup_s + duration_s``; measure the daemon."""
    with tempfile.TemporaryDirectory(prefix="rasauv-bench-daemon-") as tmp:
        directory = Path(tmp)
        emulate_config, daemon_config = _configs(directory)
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(_ROOT)}
        env.pop("NOTIFY_SOCKET", None)
        python = [sys.executable]
        profile_out = directory / "daemon.prof"
        daemon_argv = [*python, "-m", "autonomy.cli", "daemon", "--config", str(daemon_config)]
        if profile:
            daemon_argv = [*python, "-m", "cProfile", "-o", str(profile_out), *daemon_argv[1:]]
        emulator = subprocess.Popen(
            [*python, "-m", "autonomy.cli", "emulate", "--config", str(emulate_config)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
            cwd=directory,
        )
        daemon = subprocess.Popen(
            daemon_argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env, cwd=directory
        )
        seen: list[str] = []
        try:
            _wait_for(daemon, r"mission started", 90.0, seen)
            time.sleep(warmup_s)
            wall0, cpu0, emu0 = time.monotonic(), cpu_seconds(daemon.pid), cpu_seconds(emulator.pid)
            time.sleep(duration_s)
            wall1, cpu1, emu1 = time.monotonic(), cpu_seconds(daemon.pid), cpu_seconds(emulator.pid)
            memory = memory_kb(daemon.pid)
            daemon.send_signal(signal.SIGTERM)
            stop = _STOP_LINE.search(_wait_for(daemon, r"stopped \(SIGTERM\)", 30.0, seen))
            daemon.wait(timeout=30)
        finally:
            for proc in (daemon, emulator):
                if proc.poll() is None:
                    proc.send_signal(signal.SIGTERM)
                    try:
                        proc.wait(timeout=15)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait()
        assert stop is not None
        wall = wall1 - wall0
        user, system = cpu1[0] - cpu0[0], cpu1[1] - cpu0[1]
        modes = [m.group(1) for line in seen if (m := re.search(r"mode (\w+) \(", line))]
        return DaemonBenchResult(
            duration_s=round(wall, 2),
            warmup_s=warmup_s,
            estimator_hz=20.0,
            cpu_percent_of_core=round(100.0 * (user + system) / wall, 2),
            cpu_user_s=round(user, 2),
            cpu_system_s=round(system, 2),
            rss_mb=round(memory.get("VmRSS", 0) / 1024.0, 1),
            peak_rss_mb=round(memory.get("VmHWM", 0) / 1024.0, 1),
            threads=memory.get("Threads", 0),
            ticks=int(stop.group(1)),
            overruns=int(stop.group(2)),
            tick_mean_ms=float(stop.group(3)),
            tick_max_ms=float(stop.group(4)),
            links=stop.group(5),
            modes=modes,
            emulator_cpu_percent_of_core=round(100.0 * (sum(emu1) - sum(emu0)) / wall, 2),
            profiled=profile,
            hot_spots=_hot_spots(profile_out) if profile and profile_out.is_file() else [],
        )
