"""A standard ground station, MAVProxy, connects to the SITL: sees both systems, reads and
sets parameters, changes the mode. Driven through MAVProxy's command prompt on a pipe."""

import queue
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sitl.autopilot import Params
from tests.conftest import REPO
from tests.sitl_harness import free_udp_port

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]
MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))


class Console:
    """MAVProxy with its prompt on a pipe; ``expect`` waits for a line containing text."""

    def __init__(self, args, cwd):
        self.proc = subprocess.Popen(
            args, cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip())

    def send(self, command: str) -> None:
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, text: str, timeout_s: float = 30.0) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            self.seen.append(line)
            if text in line:
                return line
        raise AssertionError(f"MAVProxy never printed {text!r}; last lines: {self.seen[-15:]}")

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=10)


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy not installed (pip install .[dev])")
def test_mavproxy_sees_vehicle_reads_params_and_changes_mode(tmp_path):
    port = free_udp_port()
    sitl = subprocess.Popen(
        [sys.executable, "sitl/vsqp_sitl.py", "--out", f"udp:127.0.0.1:{port}", "--speedup", "2"],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    gcs = Console(
        [
            sys.executable,
            MAVPROXY,
            f"--master=udpin:127.0.0.1:{port}",
            f"--state-basedir={tmp_path}",
            "--default-modules=mode,param,cmdlong,arm,link",
        ],
        cwd=tmp_path,
    )
    try:
        gcs.expect("Detected vehicle 1:1")
        gcs.expect("Detected vehicle 17:1")
        count = int(gcs.expect("Received").split("Received")[1].split()[0])
        assert count == len(Params().values)
        gcs.send("param show GUID_TIMEOUT")
        assert gcs.expect("GUID_TIMEOUT").split()[-1] == "3.0"
        gcs.send("param set GUID_TIMEOUT 2.5")
        deadline = time.monotonic() + 30
        while True:  # the SITL's PARAM_VALUE reply updates MAVProxy's table
            gcs.send("param show GUID_TIMEOUT")
            if gcs.expect("GUID_TIMEOUT").split()[-1] == "2.5":
                break
            assert time.monotonic() < deadline, "parameter never changed"
        gcs.send("mode LOITER")
        gcs.expect("LOITER")
    finally:
        gcs.close()
        sitl.terminate()
        sitl.wait(timeout=10)
