"""Shared fixtures for the interoperability tests.

- ``free_udp_port``: a function returning a UDP port on 127.0.0.1 that was free a moment ago.
- ``bin_dir``: the directory of the release binaries (``$BALLOON_BIN_DIR``, default
  ``target/release``); ``balloon_bin(name)`` returns one binary's path and fails the test if it
  was not built.
- ``spawn``: starts a process in its own process group, logs its output to a file under the
  test's tmp dir, and always kills the whole group at teardown. The log tail is printed when
  the test failed.
- ``repo_root`` / ``fixtures_dir``: paths.

Nothing here skips: a test that needs a binary that is missing fails and says why.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path
from typing import Callable, Iterator

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]

# Seconds a process gets to exit after SIGTERM before SIGKILL.
TERMINATE_GRACE_S = 5.0
# Bytes of a process log printed when a test fails.
LOG_TAIL_BYTES = 4000


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    """Keep each phase's report on the item so fixtures can see at teardown if the test failed."""
    report = yield
    setattr(item, f"rep_{report.when}", report)
    return report


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def fixtures_dir() -> Path:
    return REPO_ROOT / "tests" / "fixtures"


def _free_udp_port() -> int:
    # Bind port 0, read the port, close. Another process can take it before the test binds
    # it; on a test machine that race is rare, and the failure is a clear bind error.
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def free_udp_port() -> Callable[[], int]:
    """Call it for each port needed: ``port = free_udp_port()``."""
    return _free_udp_port


@pytest.fixture(scope="session")
def bin_dir() -> Path:
    return Path(os.environ.get("BALLOON_BIN_DIR", REPO_ROOT / "target" / "release")).resolve()


@pytest.fixture(scope="session")
def balloon_bin(bin_dir: Path) -> Callable[[str], Path]:
    def find(name: str) -> Path:
        path = bin_dir / name
        if not (path.is_file() and os.access(path, os.X_OK)):
            pytest.fail(
                f"{path} not found: build it with `cargo build --release --workspace` "
                "or set BALLOON_BIN_DIR (scripts/test.sh does both)"
            )
        return path

    return find


class Spawned:
    """A started process and its log file."""

    def __init__(self, popen: subprocess.Popen, log_path: Path, name: str) -> None:
        self.popen = popen
        self.log_path = log_path
        self.name = name

    @property
    def pid(self) -> int:
        return self.popen.pid

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.popen.poll() is None

    def kill(self) -> int | None:
        """SIGTERM to the process group, SIGKILL after the grace period. Returns the exit code."""
        if self.popen.poll() is None:
            _signal_group(self.popen.pid, signal.SIGTERM)
            try:
                self.popen.wait(TERMINATE_GRACE_S)
            except subprocess.TimeoutExpired:
                _signal_group(self.popen.pid, signal.SIGKILL)
                self.popen.wait()
        else:
            # The leader exited; children it left in the group must go too.
            _signal_group(self.popen.pid, signal.SIGKILL)
        return self.popen.returncode


def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except ProcessLookupError:
        pass


@pytest.fixture
def spawn(request, tmp_path: Path) -> Iterator[Callable[..., Spawned]]:
    """``spawn([exe, args...], name="autopilot", env={...}, stdin=...)`` -> Spawned.

    Output (stdout and stderr) goes to ``tmp_path/<name>.log``. Every process started through
    the fixture is killed at teardown, whatever the test did.
    """
    started: list[Spawned] = []

    def start(
        args: list[str | os.PathLike],
        *,
        name: str | None = None,
        env: dict[str, str] | None = None,
        cwd: str | os.PathLike | None = None,
        stdin: int | None = subprocess.DEVNULL,
    ) -> Spawned:
        name = name or Path(args[0]).name
        log_path = tmp_path / f"{name}-{len(started)}.log"
        log = open(log_path, "wb")
        full_env = dict(os.environ)
        if env:
            full_env.update(env)
        popen = subprocess.Popen(
            [str(a) for a in args],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=stdin,
            env=full_env,
            cwd=cwd,
            start_new_session=True,
        )
        log.close()  # the child holds its own descriptor
        proc = Spawned(popen, log_path, name)
        started.append(proc)
        return proc

    yield start

    failed = getattr(request.node, "rep_call", None) is not None and request.node.rep_call.failed
    for proc in reversed(started):
        code = proc.kill()
        if failed:
            tail = proc.log()[-LOG_TAIL_BYTES:]
            sys.stderr.write(f"\n--- {proc.name} (pid {proc.pid}, exit {code}) log tail ---\n{tail}\n")
