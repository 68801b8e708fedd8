"""Issue 26, the archive's part ("nothing lost, no one in"): faults of real runs.

Every test drives real parts: ``nimscore archive`` as a real process on real files,
a real size-limited tmpfs for the full disk, real non-UTF-8 file names (bytes),
real FIFOs, and a real process of another user (uid 65534) trying the archive's
local cluster. Nothing is mocked. Each test failed on the code before the fix.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from nimscore.archive.store import PING_CHUNK, PING_COLUMNS, failures_csv_path
from nimscore.devices.sonar852 import encode_reply
from nimscore.errors import InputError
from nimscore.io import write_852

zarr = pytest.importorskip("zarr")
distributed = pytest.importorskip("distributed")


def child_env() -> dict[str, str]:
    """This environment, now, with this interpreter's ``sys.path`` after its PYTHONPATH: a
    child run from ``/`` or as another user imports the same packages (read at each call,
    so that what the environment holds when a test runs reaches its children)."""
    path = [p for p in (os.environ.get("PYTHONPATH", ""), *sys.path) if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(path)}


#: Longest a run of a handful of small files may take here (a LocalCluster included).
RUN_TIMEOUT_S = 90.0


def write_file(path: str | bytes | Path, n_pings: int, seed: int, samples: int = 252) -> int:
    """A good ``.852`` file of `n_pings` pings, its bytes set by `seed`; its pings."""
    rng = np.random.default_rng(seed)
    frames = []
    for _ in range(min(n_pings, 16)):  # a few distinct pings, repeated
        echo = rng.integers(0, 20, samples).astype(np.uint8)
        at = int(rng.integers(60, samples - 20))
        echo[at : at + 8] = 120
        frames.append(encode_reply(echo, head_id=0x11, status=0x45))
    return write_852(os.fsdecode(path), [frames[i % len(frames)] for i in range(n_pings)])


def archive(
    *args: str | bytes | Path, timeout: float = RUN_TIMEOUT_S
) -> subprocess.CompletedProcess[str]:
    """``nimscore archive ARGS --workers 1 --no-progress`` as a real process."""
    cmd: list[str | bytes | Path] = [sys.executable, "-m", "nimscore", "archive", *args]
    if "--scheduler" not in args:
        cmd += ["--workers", "1"]
    try:
        return subprocess.run(
            [*cmd, "--no-progress"], capture_output=True, encoding="utf-8",
            errors="backslashreplace", env=child_env(), timeout=timeout, cwd="/",
        )  # fmt: skip
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"nimscore archive did not end within {timeout:g} s: {exc.stderr!r}")


def files_table(store: Path) -> dict[str, dict[str, object]]:
    """The store's last row of each path: status, error, n_pings (zarr only)."""
    g = zarr.open_group(str(store), mode="r")
    n = g.attrs["nimscore_archive"]["n_files"]
    cols = {k: g[k][:n] for k in ("path", "status", "error", "n_pings")}
    return {
        str(cols["path"][i]): {k: cols[k][i] for k in ("status", "error", "n_pings")}
        for i in range(n)
    }


def read_failures(store: Path) -> dict[str, str]:
    import csv

    with open(failures_csv_path(store), newline="", encoding="utf-8") as stream:
        return {row["file"]: row["error"] for row in csv.DictReader(stream)}


def name_text(name: bytes) -> str:
    """How the store writes a file name (docs/archive.md): UTF-8 text, backslashes
    doubled, each byte that is not UTF-8 as ``\\xHH``."""
    return name.replace(b"\\", b"\\\\").decode("utf-8", "backslashreplace")


def no_traceback(run: subprocess.CompletedProcess[str]) -> None:
    assert "Traceback (most recent call last)" not in run.stderr, run.stderr


# -- 1. a task that raises (a full disk) is a failure, never the end of the run -------


@pytest.fixture
def small_disk(tmp_path: Path):
    """A real tmpfs that holds the first chunk of every per-ping array and ~1.4 MiB more."""
    if os.geteuid() != 0:
        pytest.skip("mounting a size-limited tmpfs needs root (CI runs as root)")
    chunk0 = sum(np.dtype(dtype).itemsize for dtype, _, _ in PING_COLUMNS.values()) * PING_CHUNK
    mount = tmp_path / "small-disk"
    mount.mkdir()
    size_k = (chunk0 + 1_400_000) // 1024
    subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_k}k", "tmpfs", str(mount)], check=True
    )
    try:
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], check=True)


def test_a_full_disk_fails_its_task_and_the_run_goes_on(tmp_path: Path, small_disk: Path) -> None:
    """The first file fills ping chunk 0; the next two need chunk 1, which cannot fit."""
    logs = tmp_path / "logs"
    logs.mkdir()
    n_a = write_file(logs / "a.852", 31_000, seed=1)  # 12 MB: a task of its own
    write_file(logs / "b.852", 50_000, seed=2)  # slots 31 000-80 999: into chunk 1
    write_file(logs / "c.852", 40, seed=3)
    store = small_disk / "archive.zarr"
    run = archive(str(logs / "*.852"), "--out", store)
    assert run.returncode == 0, run.stderr
    no_traceback(run)
    assert "1 stored" in run.stdout and "2 failed" in run.stdout, run.stdout
    table = files_table(store)
    assert table[str(logs / "a.852")]["status"] == "done"
    for name in ("b.852", "c.852"):
        row = table[str(logs / name)]
        assert row["status"] == "failed" and "No space left on device" in str(row["error"]), row
    assert set(read_failures(store)) == {str(logs / "b.852"), str(logs / "c.852")}
    from nimscore.archive import open_archive

    ds = open_archive(store)  # only the done file's pings, whatever the failed tasks left
    assert ds.sizes["ping"] == n_a and np.all(ds["file"].values == 0)


# -- 2. file names that are not UTF-8 ---------------------------------------------------


def test_names_that_are_not_utf8_are_stored_escaped_and_skipped_on_rerun(tmp_path: Path) -> None:
    logs = os.fsencode(tmp_path / "logs")
    os.mkdir(logs)
    odd = os.path.join(logs, b"lac_\xe9t\xe9.852")
    write_file(odd, 30, seed=4)
    write_file(os.path.join(logs, b"plain.852"), 20, seed=5)
    bad = os.path.join(logs, b"bad_\xff\\x41.852")  # not UTF-8, and a real backslash
    with open(bad, "wb") as stream:
        stream.write(b"852 garbage, not a shot")
    store = tmp_path / "archive.zarr"
    pattern = os.path.join(os.fsdecode(logs), "*.852")
    log_file = tmp_path / "run.log"
    run = archive(pattern, "--out", store, "--log-file", log_file)
    assert run.returncode == 0, run.stderr
    no_traceback(run)
    assert "Logging error" not in run.stderr, run.stderr
    assert name_text(bad) in log_file.read_text(encoding="utf-8")  # the log is UTF-8 too
    assert "2 stored" in run.stdout and "1 failed" in run.stdout, run.stdout
    table = files_table(store)
    assert table[name_text(odd)]["status"] == "done"
    assert name_text(odd) == os.fsdecode(logs) + "/lac_\\xe9t\\xe9.852"
    plain = os.path.join(logs, b"plain.852")
    assert set(table) == {name_text(odd), name_text(bad), name_text(plain)}
    assert name_text(bad).endswith("/bad_\\xff\\\\x41.852")  # unambiguous
    assert list(read_failures(store)) == [name_text(bad)]  # the CSV is UTF-8 text

    again = archive(pattern, "--out", store)
    assert again.returncode == 0, again.stderr
    # The failed file has a checksum: the same bytes fail the same way, skipped too.
    assert "0 stored" in again.stdout and "3 already in the store" in again.stdout, again.stdout


# -- 3. the local cluster admits no one else --------------------------------------------

INTRUDER = textwrap.dedent(
    """
    import json, os, sys
    from distributed import Client, Security
    address = sys.argv[1]
    tries = {"tcp": address.replace("tls://", "tcp://"), "tls-own-cert": address}
    out = {"uid": os.getuid()}
    for name, where in tries.items():
        try:
            security = Security.temporary() if name == "tls-own-cert" else None
            with Client(where, security=security, timeout=4) as c:
                out[name] = "ran as uid %s" % c.run(os.getuid)
        except BaseException as exc:
            out[name] = "refused: %s" % type(exc).__name__
    print(json.dumps(out))
    """
)


def intruder_python(home: Path) -> list[str]:
    """An interpreter uid 65534 can run, with this one's packages (distributed)."""
    env = {**child_env(), "HOME": str(home)}  # its PYTHONPATH holds this one's site-packages
    for python in (sys.executable, "/usr/bin/python3", "/usr/local/bin/python3"):
        try:
            ok = subprocess.run(
                [python, "-c", "import distributed, cryptography"], env=env, cwd=home,
                user=65534, capture_output=True, timeout=60,
            ).returncode == 0  # fmt: skip
        except OSError:
            continue
        if ok:
            return [python]
    pytest.skip("no Python with distributed that uid 65534 may run")


@pytest.fixture(scope="module")
def private_cluster():
    """The archive's own local cluster (``_connect`` as a run without a client makes it)."""
    from nimscore.archive.run import _connect

    dashboard_free_before = not _listening(8787)
    client, to_close = _connect(None, 1, None)
    try:
        yield client, to_close[-1], dashboard_free_before
    finally:
        for obj in to_close:
            obj.close()


def test_the_local_cluster_refuses_another_user_and_serves_no_dashboard(
    private_cluster, tmp_path: Path
) -> None:
    if os.geteuid() != 0:
        pytest.skip("running a process as uid 65534 needs root (CI runs as root)")
    client, _, dashboard_free_before = private_cluster
    home = tmp_path / "nobody"
    home.mkdir()
    os.chown(home, 65534, 65534)
    python = intruder_python(home)
    run = subprocess.run(
        [*python, "-c", INTRUDER, client.scheduler.address], capture_output=True, text=True,
        env={**child_env(), "HOME": str(home), "DASK_TEMPORARY_DIRECTORY": str(home)},
        cwd=home, user=65534, timeout=60,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    seen = json.loads(run.stdout.strip().splitlines()[-1])
    assert seen["uid"] == 65534
    assert seen["tcp"].startswith("refused"), seen
    assert seen["tls-own-cert"].startswith("refused"), seen
    assert client.submit(os.getuid).result() == os.getuid()  # its own client works
    http = client.scheduler_info().get("services", {}).get("dashboard")
    if http is not None:  # the scheduler's HTTP server, if any: nothing behind it
        assert http != 8787 and _http_status(http, "/health") == 404
        assert _http_status(http, "/json/identity.json") == 404
        assert _http_status(http, "/status") == 404  # bokeh is installed: no dashboard
    if dashboard_free_before:
        assert not _listening(8787), "something of the archive listens on 8787"


def test_the_local_cluster_serves_the_dashboard_only_when_asked() -> None:
    """Rule (local_cluster, dashboard): with bokeh installed (the test extra has it, as
    ``dask[complete]`` would), an address given serves Dask's dashboard there; the
    check above sees it, so its 404 for the default cluster means something."""
    import bokeh  # noqa: F401  (the dashboard needs it; a missing one fails here)

    from nimscore.archive.cluster import local_cluster

    with local_cluster(1, dashboard="127.0.0.1:0") as cluster:
        http = cluster.scheduler.services["dashboard"].port
        assert http != 8787 and _http_status(http, "/status") == 200


def test_the_local_cluster_has_a_worker_per_cpu_by_default(monkeypatch) -> None:
    """Rule (process_archive, workers=None): the local cluster has one worker process per
    CPU ``os.cpu_count()`` reports (3 here, patched), and one when it reports none; its
    client does not become the process's default client."""
    from distributed.client import _get_global_client

    from nimscore.archive.run import _connect

    before = _get_global_client()
    for cpus, want in ((3, 3), (None, 1)):
        monkeypatch.setattr(os, "cpu_count", lambda n=cpus: n)
        client, to_close = _connect(None, None, None)
        try:
            assert len(client.scheduler_info()["workers"]) == want, cpus
            # the client made here is the run's own, never the process's default one
            assert _get_global_client() is before
        finally:
            for obj in to_close:
                obj.close()


def test_task_error_tells_outcomes_from_every_kind_of_failure() -> None:
    """Rule (task_error): only a finished task's list is its outcomes; a finished task
    that returned anything else, an errored one even with a list, Dask's
    ``(type, exception, traceback)`` triple and a bare exception are errors; a tuple
    that is not such a triple is a TypeError naming the task, never taken apart."""
    from types import SimpleNamespace

    from nimscore.archive.run import task_error

    done, failed = (
        SimpleNamespace(status="finished", key="t1"),
        SimpleNamespace(status="error", key="t2"),
    )
    boom = MemoryError("out of memory")
    assert task_error(done, []) is None and task_error(done, [1]) is None
    assert isinstance(task_error(done, "x"), TypeError)
    assert isinstance(task_error(failed, [1]), TypeError)
    assert task_error(failed, (MemoryError, boom, None)) is boom
    assert task_error(failed, boom) is boom
    for odd in ((1, 2), (1, boom), (MemoryError, "not an exception", None)):
        err = task_error(done, odd)
        assert isinstance(err, TypeError) and "t1" in str(err), odd


def security_file(folder: Path, security: object) -> Path:
    """``folder/security.yaml`` naming the CA, certificate and key of `security` (a
    ``distributed.Security`` holding them in memory), written beside it."""
    (folder / "ca.pem").write_text(security.tls_ca_file)  # type: ignore[attr-defined]
    (folder / "cert.pem").write_text(security.tls_client_cert)  # type: ignore[attr-defined]
    (folder / "key.pem").write_text(security.tls_client_key)  # type: ignore[attr-defined]
    path = folder / "security.yaml"
    path.write_text(
        "distributed:\n  comm:\n    tls:\n      ca-file: ca.pem\n"
        "      client:\n        cert: cert.pem\n        key: key.pem\n"
    )
    return path


def test_a_tls_scheduler_is_reached_with_a_security_file(private_cluster, tmp_path: Path) -> None:
    """``--scheduler tls://... --security FILE``: the cluster's certificate, from files."""
    client, cluster, _ = private_cluster
    security_file(tmp_path, cluster.security)
    n = write_file(tmp_path / "a.852", 12, seed=10)
    address = client.scheduler.address
    store = tmp_path / "s.zarr"
    run = archive(tmp_path / "a.852", "--out", store, "--scheduler", address,
                  "--security", tmp_path / "security.yaml")  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert f"1 stored ({n} pings)" in run.stdout, run.stdout
    refused = archive(tmp_path / "a.852", "--out", tmp_path / "t.zarr", "--scheduler", address)
    assert refused.returncode == 2 and "--security" in refused.stderr, refused.stderr
    no_traceback(refused)
    # In Python: a client of its own, never made dask's default (a user's own client stays it)
    from distributed.client import _get_global_client

    from nimscore.archive.cluster import connect_scheduler, load_security

    own = connect_scheduler(address, load_security(tmp_path / "security.yaml"))
    try:
        assert own.submit(sum, [1, 2]).result(timeout=30) == 3
        assert _get_global_client() is not own
    finally:
        own.close()


def _http_status(port: int, path: str) -> int:
    """The HTTP status of a real GET of 127.0.0.1:`port` `path`."""
    import urllib.error
    import urllib.request

    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as reply:
            return int(reply.status)
    except urllib.error.HTTPError as exc:
        return int(exc.code)


def _listening(port: int) -> bool:
    """Whether a real TCP connect to 127.0.0.1:`port` succeeds."""
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


# -- 4. a bad scheduler fails fast; duplicates counted once; FIFOs refused --------------


def test_a_scheduler_that_does_not_exist_fails_fast_with_one_line(tmp_path: Path) -> None:
    write_file(tmp_path / "a.852", 5, seed=6)
    t0 = time.monotonic()
    run = archive(tmp_path / "a.852", "--out", tmp_path / "s.zarr", "--scheduler", "bogus")
    took = time.monotonic() - t0
    assert run.returncode == 2, run.stderr
    no_traceback(run)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "nimscore" in lines[0] and "scheduler bogus" in lines[0], lines
    assert took < 15.0, f"took {took:.1f} s"


def test_a_listener_that_never_answers_is_given_up_after_the_connect_timeout() -> None:
    """A port that accepts the TCP connection but never speaks (an HTTP port such as the
    dashboard's 8787 given as the scheduler): the probe gives up after CONNECT_TIMEOUT_S
    (5 s) with a ClusterError naming it. distributed's own connect timeout covers only
    the TCP connect, and its handshake read waited forever."""
    from nimscore.archive.cluster import CONNECT_TIMEOUT_S, ClusterError, probe_scheduler

    assert CONNECT_TIMEOUT_S == 5.0  # the documented wait (docs/archive.md)
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(1)
        address = f"tcp://127.0.0.1:{silent.getsockname()[1]}"
        t0 = time.monotonic()
        with pytest.raises(ClusterError, match=r"cannot connect within 5 s \(TimeoutError"):
            probe_scheduler(address)
    assert time.monotonic() - t0 >= CONNECT_TIMEOUT_S - 0.1  # it did wait that long


def test_a_security_file_with_a_plain_tcp_address_is_a_usage_error(tmp_path: Path) -> None:
    """A security file asks for encryption (require_encryption): a tcp:// scheduler then
    is an InputError naming --security, not distributed's bare RuntimeError."""
    from distributed import Security

    from nimscore.archive.cluster import load_security, probe_scheduler

    security = load_security(security_file(tmp_path, Security.temporary()))
    assert security.require_encryption
    with pytest.raises(InputError, match=r"--security.*needs a tls:// address"):
        probe_scheduler("tcp://127.0.0.1:9", security)


def test_the_summary_counts_the_pings_of_duplicates_once(tmp_path: Path) -> None:
    n_a = write_file(tmp_path / "a.852", 40, seed=7)
    (tmp_path / "a-copy.852").write_bytes((tmp_path / "a.852").read_bytes())
    n_b = write_file(tmp_path / "b.852", 25, seed=8)
    store = tmp_path / "s.zarr"
    run = archive(str(tmp_path / "*.852"), "--out", store)
    assert run.returncode == 0, run.stderr
    assert "2 stored" in run.stdout and "1 duplicates" in run.stdout, run.stdout
    assert f"({n_a + n_b} pings)" in run.stdout, run.stdout
    from nimscore.archive import open_archive

    assert open_archive(store).sizes["ping"] == n_a + n_b


def test_fifos_among_the_inputs_are_refused_not_opened(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    write_file(logs / "a.852", 30, seed=9)
    os.mkfifo(logs / "pipe.852")
    os.mkfifo(tmp_path / "named.852")
    store = tmp_path / "s.zarr"
    run = archive(str(logs / "*.852"), tmp_path / "named.852", "--out", store, timeout=60)
    assert run.returncode == 0, run.stderr
    assert "1 stored" in run.stdout and "2 failed" in run.stdout, run.stdout
    failures = read_failures(store)
    assert set(failures) == {str(logs / "pipe.852"), str(tmp_path / "named.852")}
    assert all("FIFO" in why and "not a regular file" in why for why in failures.values())
    again = archive(str(logs / "*.852"), tmp_path / "named.852", "--out", store, timeout=60)
    assert again.returncode == 0 and "1 already in the store" in again.stdout, again.stdout


def test_out_of_memory_and_a_dead_worker_are_task_errors(private_cluster) -> None:
    """What a real cluster reports for a task that hits MemoryError, or kills its worker
    (last here: it restarts the shared cluster's worker), is an error the run records."""
    from dask.distributed import as_completed

    from nimscore.archive.regions import Region
    from nimscore.archive.run import task_error, task_failures

    client, _, _ = private_cluster
    futures = [
        client.submit(bytearray, 1 << 62, pure=False),  # a real MemoryError on the worker
        client.submit(list, "ab", pure=False),  # a task that returns a list: no error
    ]
    # Only once those two are done: a task queued on the worker that dies is lost with it
    # (under load the list was, now and then: KilledWorker for it too).
    deadline = time.monotonic() + 60.0
    while any(f.status == "pending" for f in futures) and time.monotonic() < deadline:
        time.sleep(0.05)
    futures.append(client.submit(os._exit, 1, pure=False))  # the worker dies, each retry
    errors = {}
    finished = as_completed(futures, with_results=True, raise_errors=False, loop=client.loop)
    for future, result in finished:
        errors[future.key] = task_error(future, result)
    kinds = [type(errors[f.key]).__name__ for f in futures]
    assert kinds == ["MemoryError", "NoneType", "KilledWorker"], errors
    (failure,) = task_failures(Region(0, 0, ("a.852",), (3,)), errors[futures[0].key])
    assert failure.error.startswith("TaskError: MemoryError") and failure.checksum == ""
