"""Real stop signals sent to real ``nimscore`` processes at random moments.

Each run starts ``python -m nimscore ...`` against a simulated device served
from this process (a loopback TCP port), waits for a random moment -- most of
them inside the critical window (the relay on, pings being recorded), some
from the very start, before the process has installed its handlers -- and
sends the signal with :func:`os.kill`. The relay's state is then asked of the
simulated board itself, never of the driver. Runs go four at a time, each
worker with its own simulated board, so the file stays quick on two cores.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

import nimscore
from nimscore.devices.relay import RelayBoard, WaterSampler, switch_off
from nimscore.io import read_852
from nimscore.sim.relay import SimulatedRelayBoard
from nimscore.sim.sonar852 import SimulatedSonar852

CLI = [sys.executable, "-m", "nimscore"]
# The child imports the very package this process imported (installed or not).
PACKAGE_ROOT = Path(nimscore.__file__).resolve().parents[1]
ENV = {
    **os.environ,
    "PYTHONPATH": os.pathsep.join([str(PACKAGE_ROOT), os.environ.get("PYTHONPATH", "")]),
}
OFF8 = (False,) * 8
RUNS = 20
WORKERS = 4
STOPS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [*CLI, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV
    )


def _wait_for(cond, proc, timeout=15.0) -> bool:
    """Poll ``cond()`` until true (True) or the process ended / timed out (False)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.002)
    return False


def _finish(proc: subprocess.Popen[str]) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=30)
    return proc.returncode, out, err


def _check_exit(code: int, err: str, sig: int) -> str:
    """How the process ended: 'handled' (128 + signal), 'finished' (0), 'killed' (before
    its handlers were installed: Python's own SIGINT handler may print a traceback of
    the import it interrupted); anything else fails."""
    if code == -sig:
        return "killed"
    assert "Traceback" not in err, err
    if code == 128 + sig:
        return "handled"
    if code == 0:
        return "finished"
    raise AssertionError((code, err))


def _parallel(job, runs):
    """``job(worker, run)`` for every run, ``WORKERS`` at a time; the results."""
    with ThreadPoolExecutor(WORKERS) as pool:
        return list(pool.map(job, range(runs)))


# -- relay pulse ----------------------------------------------------------------------------
def _pulse_runs(sigs, seed: int, runs: int, *, second_signal: bool = False) -> list[str]:
    rng = random.Random(seed)
    plans = [(rng.randint(1, 8), rng.random() < 0.15, rng.uniform(0.0, 0.3), rng.choice(sigs),
              rng.uniform(0.0, 0.05)) for _ in range(runs)]  # fmt: skip
    latency = 0.03 if second_signal else 0.002
    sims = [SimulatedRelayBoard("tcp", latency=latency).start() for _ in range(WORKERS)]
    free = list(sims)

    def job(i: int) -> str:
        relay, from_start, delay, sig, delay2 = plans[i]
        sim = free.pop()
        try:
            proc = _start("relay", "pulse", str(relay), "--seconds", "0.25", "--port", sim.url)
            if not from_start:
                _wait_for(lambda: sim.states[relay - 1], proc)
            time.sleep(delay)
            os.kill(proc.pid, sig)
            if second_signal:
                time.sleep(delay2)
                if proc.poll() is None:
                    os.kill(proc.pid, sig)
            code, _, err = _finish(proc)
            assert sim.states == OFF8, (sig, i, sim.states, err)  # the board's own state
            how = signal.Signals(sig).name + ":" + _check_exit(code, err, sig)
            if second_signal and "stopping once the current step is done" in err:
                how += "+shielded"
            return how
        finally:
            free.append(sim)

    try:
        return _parallel(job, runs)
    finally:
        for sim in sims:
            sim.stop()


def test_relay_pulse_stopped_by_sigterm_or_sighup_leaves_the_relay_off():
    how = _pulse_runs((signal.SIGTERM, signal.SIGHUP), seed=1, runs=RUNS)
    assert len(how) == RUNS
    for name in ("SIGTERM", "SIGHUP"):  # both signals, most of them during the pulse
        assert sum(h == f"{name}:handled" for h in how) >= RUNS // 4, how


def test_a_second_signal_during_the_switch_off_does_not_abandon_it():
    how = _pulse_runs(STOPS, seed=100, runs=RUNS // 2, second_signal=True)
    assert len(how) == RUNS // 2
    assert sum("shielded" in h for h in how) >= 1, how  # some hit the switch-off itself


# -- relay on -------------------------------------------------------------------------------
def test_relay_on_stopped_by_a_signal_is_on_only_if_it_said_so():
    rng = random.Random(7)
    plans = [(rng.randint(1, 8), rng.choice(STOPS), rng.random() < 0.3, rng.uniform(0, 0.12))
             for _ in range(RUNS)]  # fmt: skip
    sims = [SimulatedRelayBoard("tcp", latency=0.1).start() for _ in range(WORKERS)]
    free = list(sims)

    def job(i: int) -> str:
        relay, sig, from_start, delay = plans[i]
        sim = free.pop()
        try:
            sim.set_states(OFF8)
            proc = _start("relay", "on", str(relay), "--port", sim.url)
            if from_start:
                delay += rng.uniform(0.0, 0.6)
            else:  # the board has switched; its acknowledgement is 0.1 s away
                _wait_for(lambda: sim.states[relay - 1], proc)
            time.sleep(delay)
            os.kill(proc.pid, sig)
            code, out, err = _finish(proc)
            said_on = out == f"relay {relay} on\n"
            assert sim.states[relay - 1] == said_on, (i, code, out, err)
            assert sum(sim.states) == int(said_on)
            return _check_exit(code, err, sig)
        finally:
            free.append(sim)

    try:
        how = _parallel(job, RUNS)
    finally:
        for sim in sims:
            sim.stop()
    assert how.count("handled") >= 3, how


# -- sonar record ---------------------------------------------------------------------------
def test_sonar_record_stopped_by_a_signal_keeps_every_complete_ping(tmp_path):
    rng = random.Random(11)
    plans = [(rng.choice(STOPS), rng.uniform(0.0, 0.4)) for _ in range(RUNS)]
    sims = [SimulatedSonar852("tcp", timing=0.2).start() for _ in range(WORKERS)]
    free = list(sims)

    def job(i: int) -> int:
        sig, delay = plans[i]
        out = tmp_path / f"run{i}.852"
        sim = free.pop()
        try:
            proc = _start("sonar", "record", "--port", sim.url, "--out", str(out),
                          "--count", "100000", "--timeout", "2")  # fmt: skip
            assert _wait_for(lambda: out.exists() and out.stat().st_size > 0, proc), proc.stderr
            time.sleep(delay)
            os.kill(proc.pid, sig)
            code, _, err = _finish(proc)
            assert _check_exit(code, err, sig) == "handled", (code, err)
            rec = read_852(out)  # no partial record: read without allow_truncated
            assert len(rec) >= 1
            return len(rec)
        finally:
            free.append(sim)

    try:
        counts = _parallel(job, RUNS)
    finally:
        for sim in sims:
            sim.stop()
    assert len(counts) == RUNS and min(counts) >= 1


# -- survey ---------------------------------------------------------------------------------
def test_survey_stopped_by_a_signal_exits_cleanly(tmp_path):
    rng = random.Random(13)
    plans = [(rng.choice(STOPS), rng.uniform(0.0, 0.3)) for _ in range(RUNS)]

    def job(i: int) -> str:
        sig, delay = plans[i]
        out = tmp_path / f"survey{i}"
        proc = _start("survey", "--no-plots", "--no-scan", "--speed", "1000", "--out", str(out))
        # the survey has started once its depth log exists
        _wait_for(lambda: (out / "depth_profile.csv").exists(), proc, timeout=30)
        time.sleep(delay)
        os.kill(proc.pid, sig)
        code, _, err = _finish(proc)
        how = _check_exit(code, err, sig)
        assert how != "killed", (code, err)  # handlers were in place during the survey
        return how

    how = _parallel(job, RUNS)
    assert how.count("handled") >= RUNS // 2, how


# -- simulators -----------------------------------------------------------------------------
def test_simulators_stop_cleanly_on_every_stop_signal():
    rng = random.Random(17)
    plans = [(("relay", "sonar")[i % 2], rng.choice(STOPS), rng.uniform(0, 0.2))
             for i in range(RUNS)]  # fmt: skip

    def job(i: int) -> None:
        device, sig, delay = plans[i]
        proc = _start("sim", device, "--tcp")
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        assert url.startswith("socket://127.0.0.1:")
        time.sleep(delay)
        os.kill(proc.pid, sig)
        code, _, err = _finish(proc)
        assert code == 0 and "Traceback" not in err, (device, sig, code, err)

    _parallel(job, RUNS)


# -- the water sampler in-process: exceptions that are not errors ---------------------------
class _Raising(RelayBoard):
    """A real board over a pty whose first ``off`` raises ``exc`` before sending."""

    def __init__(self, port, exc):
        super().__init__(port)
        self.exc = exc
        self.offs = 0

    def off(self, n):
        self.offs += 1
        if self.offs == 1:
            raise self.exc
        super().off(n)


@pytest.mark.parametrize("exc", [SystemExit(3), GeneratorExit(), KeyboardInterrupt()],
                         ids=["SystemExit", "GeneratorExit", "KeyboardInterrupt"])  # fmt: skip
def test_water_sampler_switches_off_through_any_base_exception(exc):
    with SimulatedRelayBoard() as sim, _Raising(sim.url, exc) as board:
        with pytest.raises(type(exc)):
            WaterSampler(board, relay=4, pulse_s=0.02).trigger()
        assert sim.states == OFF8 and board.offs == 2


@pytest.mark.parametrize(
    "exc", [SystemExit(1), GeneratorExit()], ids=["SystemExit", "GeneratorExit"]
)
def test_water_sampler_pulse_ended_by_base_exception_switches_off(exc):
    def check():
        raise exc

    with SimulatedRelayBoard() as sim, RelayBoard(sim.url) as board:
        with pytest.raises(type(exc)):
            WaterSampler(board, relay=5, pulse_s=2.0).trigger(check=check)
        assert sim.states == OFF8 and len(sim.pulse_durations(5)) == 1


def test_switch_off_is_public_and_checks_its_arguments():
    from nimscore.errors import InputError

    with SimulatedRelayBoard() as sim, RelayBoard(sim.url) as board:
        board.on(2)
        switch_off(board, 2)
        assert sim.states == OFF8
        with pytest.raises(InputError) as info:
            switch_off(board, 2, attempts=0)
        assert info.value.argument == "attempts"


def test_stop_signal_handlers_are_restored_and_codes_follow_the_shell():
    from nimscore.cli._signals import STOP_SIGNALS, Interrupted, exit_code, long_running

    before = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}

    @long_running
    def command() -> int:
        assert all(signal.getsignal(sig) is not before[sig] for sig in STOP_SIGNALS)
        os.kill(os.getpid(), signal.SIGHUP)
        time.sleep(1.0)  # the handler raises here
        return 0

    assert command() == 129
    assert {sig: signal.getsignal(sig) for sig in STOP_SIGNALS} == before
    assert [exit_code(Interrupted(s)) for s in STOP_SIGNALS] == [130, 143, 129]
    assert exit_code(KeyboardInterrupt()) == 130


def test_simulated_nims_stop_timeout_is_checked(tmp_path):
    from nimscore.errors import InputError
    from nimscore.sim.nims import SimulatedNims

    with SimulatedNims(tmp_path, time_scale=50) as sim:
        with pytest.raises(InputError) as info:
            sim.stop(timeout=float("inf"))
        assert info.value.argument == "timeout"
