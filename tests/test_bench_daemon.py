"""`rasauv bench daemon`'s measuring parts: a process's CPU time and memory from /proc (Linux)."""

from __future__ import annotations

import os
import resource
import time

from autonomy.bench.daemon import cpu_seconds, memory_kb


def test_cpu_seconds_are_this_processs_user_and_system_time() -> None:
    before = cpu_seconds(os.getpid())
    deadline = time.process_time() + 0.2
    while time.process_time() < deadline:  # burn 0.2 s of CPU
        pass
    after = cpu_seconds(os.getpid())
    usage = resource.getrusage(resource.RUSAGE_SELF)
    assert sum(after) - sum(before) >= 0.15
    assert abs(sum(after) - (usage.ru_utime + usage.ru_stime)) < 0.1  # the same clock the kernel reports


def test_memory_is_read_from_proc_status() -> None:
    mem = memory_kb(os.getpid())
    assert mem["VmHWM"] >= mem["VmRSS"] > 10_000 and mem["Threads"] >= 1
    assert abs(mem["VmHWM"] - resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) < 5_000
