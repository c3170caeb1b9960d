"""The shared fixtures do what later tests rely on: ports bind, processes die at teardown."""

from __future__ import annotations

import os
import socket
import sys
import time


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); it is dead for our purposes.
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_free_udp_port_is_bindable(free_udp_port):
    port = free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))
        assert s.getsockname()[1] == port


def test_spawn_logs_output_and_kills_the_whole_process_group(spawn):
    # The spawned process starts a grandchild and reports its pid; both must die on kill().
    script = (
        "import subprocess, sys, time\n"
        "child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'])\n"
        "print('child', child.pid, flush=True)\n"
        "time.sleep(600)\n"
    )
    proc = spawn([sys.executable, "-c", script], name="parent")
    deadline = time.monotonic() + 10
    while "child" not in proc.log():
        assert time.monotonic() < deadline, "no output from the spawned process"
        time.sleep(0.05)
    child_pid = int(proc.log().split()[1])
    assert proc.alive() and _alive(child_pid)
    proc.kill()
    deadline = time.monotonic() + 5
    while _alive(child_pid):
        assert time.monotonic() < deadline, "grandchild survived the group kill"
        time.sleep(0.05)
    assert not proc.alive()


def test_bin_dir_defaults_to_target_release(bin_dir, repo_root):
    expected = os.environ.get("BALLOON_BIN_DIR", str(repo_root / "target" / "release"))
    assert bin_dir == type(bin_dir)(expected).resolve()
