"""`nimscore relay ...` against `nimscore sim relay`, as a field user runs them."""

from __future__ import annotations

import subprocess
import sys

CLI = [sys.executable, "-m", "nimscore"]


def test_relay_cli_against_the_simulated_board():
    sim = subprocess.Popen(
        [*CLI, "sim", "relay", "--seconds", "60"], stdout=subprocess.PIPE, text=True
    )
    try:
        url = sim.stdout.readline().strip()
        assert url.startswith("/dev/pts/")

        def run(*args):
            return subprocess.run([*CLI, "relay", *args, "--port", url], capture_output=True,
                                  text=True, timeout=60)  # fmt: skip

        assert run("test").stdout.split() == ["85", "run"]
        assert run("on", "3").returncode == 0
        status = run("status")
        assert status.returncode == 0
        assert status.stdout.splitlines() == [
            f"{n} {'on' if n == 3 else 'off'}" for n in range(1, 9)
        ]
        assert run("off", "3").returncode == 0
        assert "3 off" in run("status").stdout
        bad = run("on", "9")
        assert bad.returncode != 0 and "Traceback" not in bad.stderr
    finally:
        sim.terminate()
        sim.wait(timeout=10)
