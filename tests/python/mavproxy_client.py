"""MAVProxy as the tests drive it: one headless MAVProxy process fed through a pipe, its output
read back from the spawn log. Shared by the MAVProxy tests (missions, fence, signing, the
high-latency link), so that how MAVProxy is started and read lives in one place.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]


class MavProxy:
    """A MAVProxy process on `--master=udpout:127.0.0.1:PORT` with the given modules.

    `modules` is MAVProxy's `--default-modules` list; `load` names extra modules from
    `tools/mavproxy` (e.g. `balloon_modes`); `mavlink2` forces MAVLink 2 from the first frame
    (MAVProxy's fence module needs it). HOME points at an empty directory of the test, so no
    user configuration is read.
    """

    def __init__(self, spawn, port: int, tmp_path: Path, modules: str, load: tuple[str, ...] = (), mavlink2: bool = False):
        home = tmp_path / "home"
        home.mkdir(parents=True, exist_ok=True)
        env = {"HOME": str(home), "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(REPO_ROOT / "tools" / "mavproxy")}
        if mavlink2:
            env["MAVLINK20"] = "1"
        self.proc = spawn(
            [
                sys.executable,
                Path(sys.executable).parent / "mavproxy.py",
                f"--master=udpout:127.0.0.1:{port}",
                f"--default-modules={modules}",
                *[f"--load-module={name}" for name in load],
                f"--state-basedir={tmp_path / 'mavproxy'}",
                "--source-system=255",
            ],
            name="mavproxy",
            env=env,
            cwd=REPO_ROOT,
            stdin=subprocess.PIPE,
        )
        self.read_to = 0

    def alive(self) -> bool:
        return self.proc.alive()

    def send(self, line: str):
        self.proc.popen.stdin.write((line + "\n").encode())
        self.proc.popen.stdin.flush()

    def wait_for(self, pattern: str, timeout_s: float = 30.0) -> str:
        """Waits until the output after the last match contains `pattern` (a regex); returns
        the output up to the end of the match."""
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            text = self.proc.log()
            found = re.search(pattern, text[self.read_to :])
            if found:
                chunk = text[self.read_to : self.read_to + found.end()]
                self.read_to += found.end()
                return chunk
            assert self.proc.alive(), f"MAVProxy exited:\n{text[-3000:]}"
            time.sleep(0.1)
        raise AssertionError(f"MAVProxy never printed {pattern!r}; output since:\n{self.proc.log()[self.read_to:][-3000:]}")

    def printed(self, pattern: str, timeout_s: float = 30.0):
        """Waits until the whole output so far (printed at any time) contains `pattern`."""
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            if re.search(pattern, self.proc.log()):
                return
            assert self.proc.alive(), f"MAVProxy exited:\n{self.proc.log()[-3000:]}"
            time.sleep(0.1)
        raise AssertionError(f"MAVProxy never printed {pattern!r}:\n{self.proc.log()[-3000:]}")
