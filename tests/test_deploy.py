"""The deployment files: the systemd unit verifies and is hardened as intended; install.sh parses and dry-runs.

install.sh is never run for real here (it would create a system user and
write /etc, /opt and /var): only ``bash -n``, shellcheck where installed, and
``--dry-run``, which must change nothing.  ``systemd-analyze verify`` refuses
a unit whose ExecStart binary is missing, and /opt/rasauv/venv/bin/rasauv
does not exist on a development machine, so the unit is verified as a copy
whose ExecStart runs /bin/true with the same arguments; every other line is
the shipped one.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "deploy" / "systemd" / "rasauv@.service"
INSTALL = ROOT / "deploy" / "install.sh"
EXEC_START = "/opt/rasauv/venv/bin/rasauv daemon --config /etc/rasauv/vehicle-%i.toml"


def _unit_entries(text: str) -> dict[str, dict[str, list[str]]]:
    """Sections -> key -> every value given (a unit may repeat a key: Environment=, SystemCallFilter=)."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] = {}
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            current = sections.setdefault(line[1:-1], {})
            continue
        key, sep, value = line.partition("=")
        assert sep, f"not KEY=VALUE: {line!r}"
        current.setdefault(key, []).append(value)
    return sections


@pytest.fixture(scope="module")
def service() -> dict[str, list[str]]:
    return _unit_entries(UNIT.read_text())["Service"]


def _one(service: dict[str, list[str]], key: str) -> str:
    values = service.get(key, [])
    assert len(values) == 1, f"{key}: expected one value, got {values}"
    return values[0]


def test_the_unit_is_a_notify_service_with_a_watchdog_restarted_on_failure(service: dict[str, list[str]]) -> None:
    assert _one(service, "Type") == "notify"
    assert _one(service, "NotifyAccess") == "main"
    assert _one(service, "ExecStart") == EXEC_START
    assert _one(service, "WatchdogSec") == "10s"
    assert _one(service, "Restart") == "on-failure"
    assert _one(service, "RestartSec") == "2s"
    assert _one(service, "KillSignal") == "SIGTERM"
    assert _one(service, "TimeoutStopSec") == "15s"
    assert (_one(service, "User"), _one(service, "Group")) == ("rasauv", "rasauv")
    assert "RASAUV_TABLES=/var/lib/rasauv/tables" in service["Environment"]


def test_the_unit_writes_only_its_state_and_log_directories(service: dict[str, list[str]]) -> None:
    assert _one(service, "ProtectSystem") == "strict"
    assert _one(service, "ReadWritePaths").split() == ["/var/lib/rasauv", "/var/log/rasauv"]
    assert _one(service, "StateDirectory") == "rasauv/vehicle-%i"
    assert _one(service, "LogsDirectory") == "rasauv/vehicle-%i"
    for key in ("ProtectHome", "PrivateTmp", "NoNewPrivileges", "PrivateDevices"):
        assert _one(service, key) == "yes", key
    assert _one(service, "CapabilityBoundingSet") == ""


def test_the_unit_allows_the_socket_families_of_its_wires(service: dict[str, list[str]]) -> None:
    families = set(_one(service, "RestrictAddressFamilies").split())
    # UNIX: the notify socket and the journal; INET/INET6: MAVLink and Zenoh; NETLINK: python-can; CAN: SocketCAN.
    assert families == {"AF_UNIX", "AF_INET", "AF_INET6", "AF_NETLINK", "AF_CAN"}


def _verifiable_copy(tmp_path: Path) -> Path:
    """The shipped unit with ExecStart's binary replaced by /bin/true (see the module docstring)."""
    text = UNIT.read_text()
    assert text.count(f"ExecStart={EXEC_START}\n") == 1
    copy = tmp_path / "rasauv@.service"
    copy.write_text(text.replace("ExecStart=/opt/rasauv/venv/bin/rasauv ", "ExecStart=/bin/true "))
    return copy


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_systemd_analyze_verifies_the_unit_without_a_warning(tmp_path: Path) -> None:
    copy = _verifiable_copy(tmp_path)
    done = subprocess.run(
        ["systemd-analyze", "verify", str(copy.parent / "rasauv@1.service")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    # verify exits 0 on an unknown key or a bad value and only warns: any line about our unit fails the test.
    ours = [line for line in (done.stdout + done.stderr).splitlines() if "rasauv@" in line]
    assert done.returncode == 0 and not ours, done.stdout + done.stderr


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze is not installed")
def test_systemd_rates_the_unit_well_hardened(tmp_path: Path) -> None:
    copy = _verifiable_copy(tmp_path)
    done = subprocess.run(
        ["systemd-analyze", "security", "--offline=yes", str(copy.parent / "rasauv@1.service")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    found = re.search(r"Overall exposure level for rasauv@1\.service: ([0-9.]+)", done.stdout)
    if found is None:
        pytest.skip(f"this systemd-analyze has no offline security review: {done.stderr.strip()[:200]}")
    # 0 is a unit that can do nothing, 10 an unprotected one; "OK" is below 2 (measured 1.5).
    assert float(found.group(1)) <= 2.0, done.stdout


# ------------------------------------------------------------------ install.sh


def _dry_run(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    prefix = tmp_path / "root"
    prefix.mkdir(exist_ok=True)
    return subprocess.run(
        ["bash", str(INSTALL), "--dry-run", "--prefix", str(prefix), "--python", sys.executable, *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_install_script_is_valid_bash() -> None:
    done = subprocess.run(["bash", "-n", str(INSTALL)], capture_output=True, text=True, timeout=30, check=False)
    assert done.returncode == 0, done.stderr


@pytest.mark.skipif(shutil.which("shellcheck") is None, reason="shellcheck is not installed")
def test_install_script_passes_shellcheck() -> None:
    done = subprocess.run(["shellcheck", str(INSTALL)], capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stdout


def test_install_script_is_strict_bash() -> None:
    lines = INSTALL.read_text().splitlines()
    assert lines[0] == "#!/usr/bin/env bash"
    assert "set -euo pipefail" in lines


def test_a_dry_run_prints_every_step_in_order_and_changes_nothing(tmp_path: Path) -> None:
    done = _dry_run(tmp_path, "--jobs", "2", str(ROOT))
    assert done.returncode == 0, done.stderr
    out = done.stdout
    root = tmp_path / "root"
    steps = [line for line in out.splitlines() if line.startswith("== ")]
    assert [s.split()[1] for s in steps] == ["system", "directories", "venv", "shared", "look-up", "systemd", "done"]
    expected = [
        f"+ install -d -m 0750 -o root -g rasauv {root}/etc/rasauv",
        f"+ install -d -m 0750 -o rasauv -g rasauv {root}/var/lib/rasauv {root}/var/log/rasauv "
        f"{root}/var/lib/rasauv/tables",
        f"+ {sys.executable} -m venv {root}/opt/rasauv/venv",
        f"+ {root}/opt/rasauv/venv/bin/python -m pip install --upgrade --no-input --disable-pip-version-check {ROOT}",
        f"+ install -m 0640 -o root -g rasauv {ROOT}/config/zenoh/peer.json5 {root}/etc/rasauv/",
        f"+ env RASAUV_TABLES={root}/var/lib/rasauv/tables {root}/opt/rasauv/venv/bin/rasauv tables build "
        f"{ROOT}/tables/remus100.toml --out {root}/var/lib/rasauv/tables/remus100 --jobs 2 --quiet",
        f"+ install -m 0644 {ROOT}/deploy/systemd/rasauv@.service {root}/etc/systemd/system/rasauv@.service",
    ]
    for line in expected:
        assert line in out.splitlines(), f"missing: {line}\n{out}"
    assert "daemon-reload skipped" in out  # the unit went under the prefix, not to this system
    assert list(root.iterdir()) == []


def test_a_dry_run_from_a_wheel_passes_it_to_pip_and_builds_the_packaged_spec(tmp_path: Path) -> None:
    wheel = tmp_path / "rasauv-0.1.0-py3-none-any.whl"
    wheel.write_bytes(b"")
    done = _dry_run(tmp_path, str(wheel))
    assert done.returncode == 0, done.stderr
    assert f"--disable-pip-version-check {wheel}" in done.stdout
    assert "a wheel carries no config/ files" in done.stdout
    assert re.search(r"rasauv tables build --out \S+/var/lib/rasauv/tables/remus100", done.stdout)


def test_a_dry_run_without_tables_skips_the_build(tmp_path: Path) -> None:
    done = _dry_run(tmp_path, "--no-tables", str(ROOT))
    assert done.returncode == 0, done.stderr
    assert "tables build" not in done.stdout
    assert "skipped (--no-tables)" in done.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((), "give a SOURCE"),
        (("/nonexistent/rasauv.whl",), "expected a wheel file"),
        (("--jobs", "0", "."), "--jobs needs a positive integer"),
        (("--frobnicate", "."), "unknown option --frobnicate"),
    ],
)
def test_the_install_script_refuses_bad_arguments(tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    done = _dry_run(tmp_path, *args)
    assert done.returncode == 2
    assert message in done.stderr


def test_a_directory_that_is_not_a_checkout_is_refused(tmp_path: Path) -> None:
    done = _dry_run(tmp_path, str(tmp_path))
    assert done.returncode == 2
    assert "without pyproject.toml" in done.stderr


def test_the_help_is_the_header() -> None:
    done = subprocess.run(["bash", str(INSTALL), "--help"], capture_output=True, text=True, timeout=30, check=False)
    assert done.returncode == 0
    assert done.stdout.startswith("Install the rasauv daemon on a vehicle computer")
    assert "--dry-run" in done.stdout
