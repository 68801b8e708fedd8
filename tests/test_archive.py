"""nimscore.archive: the per-file task, the Zarr store, and whole runs on a LocalCluster.

The runs use real Dask ``distributed`` clusters of 2 worker processes and real files:
~200 simulated recordings (tests/generators/sim852.py), the two real recordings, one
with unparseable times, one corrupt and one truncated file. The interruption test
stops a real ``nimscore archive`` process with a real SIGTERM and resumes its store.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from nimscore.archive import ArchiveStore, FileFailure, FileResult, TaskSettings, process_file
from nimscore.archive.store import StoreError, failures_csv_path
from nimscore.archive.tasks import header_sound_speed_of, processor_settings
from nimscore.cli.sonar import header_sound_speed
from nimscore.echo import EchoProcessor
from nimscore.io import read_852
from nimscore.sound import range_scale
from tests.generators import foreign852
from tests.generators.sim852 import corrupt, truncated, write_sim_files

from .conftest import ECHOSOUNDER, SCANNING

zarr = pytest.importorskip("zarr")
distributed = pytest.importorskip("distributed")

N_SIM = 200
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def archive_dir(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """One folder of .852 files: good ones (simulated, real, bad times) and two bad ones."""
    folder = tmp_path_factory.mktemp("archive") / "logs"
    sims = write_sim_files(folder, N_SIM)
    real = [Path(shutil.copy(p, folder / p.name)) for p in (ECHOSOUNDER, SCANNING)]
    bad_times = folder / "garbage-times.852"
    bad_times.write_bytes(foreign852.garbage_times(every=4, n=120)[0])
    bad = [corrupt(ECHOSOUNDER, folder / "corrupt.852"), truncated(sims[0], folder / "cut.852")]
    return {"folder": folder, "good": [*sims, *real, bad_times], "bad": bad}


def _expected(path: Path, sound_speed: float | None = None) -> dict[str, np.ndarray]:
    """What the store must hold for a file: process_batch on the whole file with its
    head's definition (the default preset, auto), scaled."""
    rec = read_852(path)
    batch = EchoProcessor.for_recording(rec).process_batch(rec.echoes, gain_db=rec.start_gain_db)
    if sound_speed is None:
        speeds = [r.sound_velocity_m_s for r in rec.records if r.sound_velocity_set]
        sound_speed = speeds[0] if speeds else 1500.0
    scale = range_scale(sound_speed)
    return {
        "range_m": batch.range_m * scale,
        "confidence": batch.confidence,
        "range_index": batch.index.astype(np.int32),
        "device_range_m": rec.profile_range_m * scale,
        "ping_time": rec.timestamps.astype("datetime64[ms]"),
        "start_gain_db": rec.start_gain_db.astype(np.float32),
        "range_setting_m": rec.range_m.astype(np.float32),
        "head_angle_deg": rec.head_angle_deg,
        "echoes": rec.echoes,
    }


def read_store(path: Path) -> dict[str, dict[str, object]]:
    """The store's done files by path, each with its row and its pings (zarr only)."""
    g = zarr.open_group(str(path), mode="r")
    meta = g.attrs["nimscore_archive"]
    n_files, n_pings = meta["n_files"], meta["n_pings"]
    table = {name: g[name][:n_files] for name in ("path", "status", "checksum", "n_pings")}
    first = g["first_ping"][:n_files]
    pings = {
        name: g[name][:n_pings]
        for name in (
            "file", "ping_in_file", "ping_time", "range_m", "range_index", "confidence",
            "device_range_m", "start_gain_db", "range_setting_m", "head_angle_deg",
        )
    }  # fmt: skip
    if "echoes" in g:
        pings["echoes"] = g["echoes"][:n_pings]
    out: dict[str, dict[str, object]] = {}
    for i in range(n_files):
        if table["status"][i] != "done":
            continue
        lo, hi = int(first[i]), int(first[i]) + int(table["n_pings"][i])
        assert np.all(pings["file"][lo:hi] == i)
        entry: dict[str, object] = {"checksum": str(table["checksum"][i])}
        for name, values in pings.items():
            if name != "file":
                entry[name] = values[lo:hi]
        entry["ping_time"] = pings["ping_time"][lo:hi].view("datetime64[ms]")
        out[str(table["path"][i])] = entry
    done = [i for i in range(n_files) if table["status"][i] == "done"]
    stored = int(sum(int(table["n_pings"][i]) for i in done))
    # Every slot is a done file's ping or empty (file -1: a failed or duplicate file's).
    assert stored + meta.get("n_empty", 0) == n_pings
    assert int(np.sum(pings["file"] >= 0)) == stored
    assert np.all(pings["range_index"][pings["file"] < 0] == -1)
    assert np.all(pings["ping_in_file"][pings["file"] < 0] == -1)  # an empty slot's fill
    return out


def _failures(store: Path) -> dict[str, str]:
    import csv

    with open(failures_csv_path(store), newline="", encoding="utf-8") as stream:
        return {row["file"]: row["error"] for row in csv.DictReader(stream)}


def assert_same_store(a: dict[str, dict[str, object]], b: dict[str, dict[str, object]]) -> None:
    assert sorted(a) == sorted(b)
    for path, entry in a.items():
        for name, values in entry.items():
            np.testing.assert_array_equal(values, b[path][name], err_msg=f"{path} {name}")


# -- the task, without Dask ---------------------------------------------------------------


@pytest.mark.parametrize("source", [ECHOSOUNDER, SCANNING])
def test_task_gives_process_batch_ranges_of_the_real_recordings(source: Path) -> None:
    result = process_file(source, TaskSettings(sound_speed_m_s=1440.0))
    assert isinstance(result, FileResult)
    want = _expected(source, 1440.0)
    for name in ("range_m", "confidence", "range_index", "device_range_m", "ping_time"):
        np.testing.assert_array_equal(getattr(result, name), want[name], err_msg=name)
    assert result.echoes is None and result.sound_speed_source == "given"
    assert np.isfinite(result.range_m).mean() > 0.5  # the core finds most bottoms


def test_task_keeps_unparseable_times_and_reads_header_sound_speed(tmp_path: Path) -> None:
    path = tmp_path / "bad-times.852"
    data, bad = foreign852.garbage_times(every=3, n=30)
    path.write_bytes(data)
    result = process_file(path, TaskSettings(echoes=True))
    assert isinstance(result, FileResult)
    assert np.flatnonzero(np.isnat(result.ping_time)).tolist() == bad
    assert result.n_bad_times == len(bad) and result.echoes is not None
    assert result.echoes.shape == (30, 252)
    (sim,) = write_sim_files(tmp_path / "sim", 1)  # file 0 records 1460 m/s
    result = process_file(sim, TaskSettings())
    assert isinstance(result, FileResult)
    assert (result.sound_speed_m_s, result.sound_speed_source) == (1460.0, "the recording's header")
    np.testing.assert_array_equal(result.range_m, _expected(sim)["range_m"])
    for source, size in ((ECHOSOUNDER, 640), (SCANNING, 384)):  # as `nimscore ranges` reads it
        rec = read_852(source)
        want = header_sound_speed(rec)
        assert header_sound_speed_of(source.read_bytes(), len(rec), size) == want


def test_task_turns_every_error_into_a_failure(tmp_path: Path) -> None:
    bad = corrupt(ECHOSOUNDER, tmp_path / "corrupt.852")
    cut = truncated(ECHOSOUNDER, tmp_path / "cut.852")
    for path, kind in ((bad, "FormatError"), (cut, "TruncatedFileError")):
        failure = process_file(path, TaskSettings())
        assert isinstance(failure, FileFailure) and failure.error.startswith(kind + ": ")
        assert len(failure.checksum) == 64 and failure.size_bytes == path.stat().st_size
    missing = process_file(tmp_path / "none.852", TaskSettings())
    assert isinstance(missing, FileFailure) and missing.error.startswith("FileNotFoundError")
    assert missing.checksum == ""
    unknown = process_file(ECHOSOUNDER, TaskSettings(preset="fast"))
    assert isinstance(unknown, FileFailure) and "preset" in unknown.error


def test_presets() -> None:
    assert processor_settings("seed") == ("seed", {})
    mode, params = processor_settings("scanning-head")
    assert mode == "robust" and params["first_level"] == 90.0
    assert processor_settings("auto", 0x10) == processor_settings("scanning-head")
    assert processor_settings("auto", 0x11) == processor_settings("robust") == ("robust", {})


# -- the store, without Dask ----------------------------------------------------------


def _results(paths: list[Path], echoes: bool = False) -> list[FileResult]:
    out = [process_file(p, TaskSettings(echoes=echoes)) for p in paths]
    assert all(isinstance(r, FileResult) for r in out)
    return out  # type: ignore[return-value]


def test_store_append_reopen_and_refuse_other_settings(tmp_path: Path) -> None:
    sims = write_sim_files(tmp_path / "in", 4)
    store = tmp_path / "s.zarr"
    results = _results(sims)
    with ArchiveStore(store) as s:
        s.append(results[:2], [FileFailure("x.852", "OSError: gone")])
        s.append(results[1:3], [])  # results[1] again: same bytes, not stored twice
        assert (s.n_files, s.status_of_checksum(results[2].checksum)) == (4, "done")
    with pytest.raises(StoreError, match="preset"):
        ArchiveStore(store, preset="seed")
    with pytest.raises(StoreError, match="echoes"):
        ArchiveStore(store, echoes=True)
    with ArchiveStore(store) as s:
        with pytest.raises(StoreError, match="another process"):
            ArchiveStore(store)
        p = str(sims[0])
        assert s.checksum_of_stat(p, sims[0].stat().st_size, sims[0].stat().st_mtime_ns)
    stored = read_store(store)
    assert sorted(stored) == sorted(str(p) for p in sims[:3])
    for r in results[:3]:
        np.testing.assert_array_equal(stored[r.path]["range_m"], r.range_m)
    assert _failures(store) == {"x.852": "OSError: gone"}
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "a.txt").write_text("x")
    with pytest.raises(StoreError, match="not a Zarr store"):
        ArchiveStore(tmp_path / "junk")


def test_store_cuts_an_uncommitted_write(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sims = write_sim_files(tmp_path / "in", 3)
    store = tmp_path / "s.zarr"
    results = _results(sims, echoes=True)
    with ArchiveStore(store, echoes=True) as s:
        s.append(results[:1], [])
    one = read_store(store)
    s = ArchiveStore(store, echoes=True)
    attrs = type(s._group.attrs)

    def killed(self: object, *args: object) -> None:  # the process dies before the commit
        raise KeyboardInterrupt

    monkeypatch.setattr(attrs, "update", killed)
    with pytest.raises(KeyboardInterrupt):
        s.append(results[1:], [])
    monkeypatch.undo()
    s._unlock()  # the process is gone: no close (which trims), its lock died with it
    g = zarr.open_group(str(store), mode="r")
    assert g["range_m"].shape[0] > g.attrs["nimscore_archive"]["n_pings"]  # written, not committed
    assert_same_store(read_store(store), one)
    with ArchiveStore(store, echoes=True) as s:  # reopening cuts the rest away
        assert s.n_files == 1 and g["range_m"].shape[0] == results[0].n_pings
        s.append(results[1:], [])
    stored = read_store(store)
    assert len(stored) == 3
    for r in results:
        assert r.echoes is not None
        np.testing.assert_array_equal(stored[r.path]["echoes"][:, : r.n_samples], r.echoes)
        np.testing.assert_array_equal(stored[r.path]["range_m"], r.range_m)


def test_predicted_pings_are_those_read_852_reads(archive_dir, tmp_path: Path) -> None:
    from nimscore.archive.regions import predict_pings

    good: list[Path] = archive_dir["good"]  # type: ignore[assignment]
    for path in [*good[:5], *good[-3:]]:
        assert predict_pings(path) == len(read_852(path)), path.name
    cut = archive_dir["bad"][1]  # type: ignore[index]
    (tmp_path / "junk.852").write_bytes(b"852\x00" + bytes(700))
    # a whole 640-byte shot's sizes under another magic; and 7 bytes of a good prefix
    shot = good[0].read_bytes()[:640]
    (tmp_path / "other.852").write_bytes(b"853" + shot[3:])
    (tmp_path / "seven.852").write_bytes(shot[:7])
    assert int.from_bytes(shot[4:6], "big") == 640
    for name in ("junk.852", "other.852", "seven.852", "missing.852"):
        assert predict_pings(tmp_path / name) == 0, name
    assert predict_pings(cut) == 0


def test_a_file_that_changed_under_the_run_fails_without_a_checksum(tmp_path: Path) -> None:
    from nimscore.archive.regions import StoredFile, process_region
    from nimscore.archive.store import N_RANGE_SAMPLES, PING_CHUNK

    sims = write_sim_files(tmp_path / "in", 2)
    n = [len(read_852(p)) for p in sims]
    with ArchiveStore(tmp_path / "s.zarr") as s:
        region = s.reserve([str(p) for p in sims], [n[0] + 3, n[1]])  # file 0 "grew"
        out = process_region(region, TaskSettings(), s.path, N_RANGE_SAMPLES, PING_CHUNK)
        assert isinstance(out[0], FileFailure) and out[0].checksum == ""
        assert out[0].error.startswith("ChangedFileError: ")
        assert isinstance(out[1], StoredFile) and out[1].first_ping == n[0] + 3
        assert s.commit([(region, out)]) == 1
        assert s.status_of_checksum(out[1].checksum) == "done"
    stored = read_store(tmp_path / "s.zarr")  # its slots are empty, file 1 is whole
    assert sorted(stored) == [str(sims[1])]
    np.testing.assert_array_equal(stored[str(sims[1])]["range_m"], _expected(sims[1])["range_m"])


# -- whole runs on LocalClusters of 2 worker processes ---------------------------------


@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as c,
    ):
        yield c


@pytest.fixture(scope="module")
def one_shot(archive_dir: dict[str, object], tmp_path_factory: pytest.TempPathFactory):
    """One uninterrupted run over the whole folder on its own LocalCluster (workers=2)."""
    from nimscore.archive import process_archive

    store = tmp_path_factory.mktemp("one-shot") / "archive.zarr"
    t0 = time.monotonic()
    summary = process_archive(
        str(archive_dir["folder"]) + "/*.852", store, workers=2, progress=False
    )
    summary["wall"] = time.monotonic() - t0
    return store, summary


def test_every_good_ping_is_stored_with_the_process_batch_range(
    archive_dir: dict[str, object], one_shot: tuple[Path, dict[str, object]]
) -> None:
    store, summary = one_shot
    good: list[Path] = archive_dir["good"]  # type: ignore[assignment]
    bad: list[Path] = archive_dir["bad"]  # type: ignore[assignment]
    assert summary["files"] == len(good) + len(bad) == N_SIM + 5
    assert (summary["processed"], summary["failed"], summary["skipped"]) == (len(good), 2, 0)
    stored = read_store(store)
    assert sorted(stored) == sorted(str(p) for p in good)
    n = 0
    for path in good:
        want = _expected(path)
        got = stored[str(path)]
        for name in ("range_m", "confidence", "range_index", "device_range_m", "ping_time",
                     "start_gain_db", "range_setting_m", "head_angle_deg"):  # fmt: skip
            np.testing.assert_array_equal(got[name], want[name], err_msg=f"{path.name} {name}")
        np.testing.assert_array_equal(got["ping_in_file"], np.arange(len(want["range_m"])))
        n += len(want["range_m"])
    assert summary["pings"] == n
    assert (
        np.isnat(stored[str(archive_dir["folder"]) + "/garbage-times.852"]["ping_time"]).sum() == 30
    )
    failures = _failures(store)
    assert sorted(failures) == sorted(str(p) for p in bad)
    assert failures[str(bad[0])].startswith("FormatError: ")
    assert failures[str(bad[1])].startswith("TruncatedFileError: ")


def test_store_reads_with_xarray(one_shot: tuple[Path, dict[str, object]]) -> None:
    xr = pytest.importorskip("xarray")
    from nimscore.archive import open_archive

    store, summary = one_shot
    ds = xr.open_zarr(store, consolidated=False)
    n_empty = ds.attrs["nimscore_archive"]["n_empty"]
    assert n_empty > 0  # the corrupt file's slots: its first shot looked right
    assert ds.sizes["ping"] == summary["pings"] + n_empty and ds.sizes["files"] == N_SIM + 5
    assert int((ds["file"] >= 0).sum()) == summary["pings"]
    assert ds["ping_time"].dtype.kind == "M" and ds["range_m"].attrs["units"] == "m"
    done = ds["status"].values == "done"
    assert int(ds["n_pings"].values[done].sum()) == summary["pings"]
    opened = open_archive(store)  # the pings only, without empty slots
    assert opened.attrs["nimscore_archive"]["preset"] == "auto"
    assert opened.sizes["ping"] == summary["pings"]
    full = ds["file"].values >= 0
    np.testing.assert_array_equal(opened["range_m"].values, ds["range_m"].values[full])


def test_a_second_run_processes_nothing_new(one_shot, archive_dir, client) -> None:
    from nimscore.archive import process_archive

    store, _ = one_shot
    before = read_store(store)
    summary = process_archive(
        str(archive_dir["folder"]) + "/*.852", store, client=client, progress=False
    )
    assert (summary["processed"], summary["failed"], summary["skipped"]) == (0, 0, N_SIM + 5)
    assert_same_store(read_store(store), before)
    assert len(_failures(store)) == 2


def test_sigterm_keeps_completed_files_and_the_resumed_run_equals_one_shot(
    one_shot, archive_dir, client, tmp_path: Path
) -> None:
    """A real `nimscore archive` process, slowed to ~20 files/s, stopped by SIGTERM."""
    from nimscore.archive import process_archive

    store = tmp_path / "interrupted.zarr"
    pattern = str(archive_dir["folder"]) + "/*.852"
    script = (
        "import sys, time\n"
        "import nimscore.archive.run as run\n"
        "from nimscore.archive.regions import process_region\n"
        "def slow(region, *args):\n"  # defined in __main__: shipped to the workers by value
        "    time.sleep(0.1 * len(region.paths))\n"
        "    return process_region(region, *args)\n"
        "run.process_region = slow\n"
        "run.TASK_MAX_FILES = 2\n"
        "run.FLUSH_SECONDS = 0.0\n"
        "from nimscore.cli import main\n"
        "if __name__ == '__main__':\n"
        "    sys.exit(main(sys.argv[1:]))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    proc = subprocess.Popen(
        [sys.executable, "-c", script, "archive", pattern, "--out", str(store),
         "--workers", "2", "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path,
    )  # fmt: skip
    meta = store / "zarr.json"
    deadline = time.monotonic() + 60
    committed = 0
    while time.monotonic() < deadline and proc.poll() is None:
        if meta.exists():
            attrs = json.loads(meta.read_text())["attributes"]
            committed = attrs.get("nimscore_archive", {}).get("n_files", 0)
            if committed >= 20:
                break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "everything written so far is kept" in err
    partial = read_store(store)
    assert committed - 2 <= len(partial) < N_SIM + 3  # the committed rows include 2 failures
    full = read_store(one_shot[0])
    for path, entry in partial.items():  # every file kept is complete and right
        for name, values in entry.items():
            np.testing.assert_array_equal(values, full[path][name], err_msg=f"{path} {name}")
    summary = process_archive(pattern, store, client=client, progress=False)
    assert summary["skipped"] >= len(partial)
    assert summary["processed"] == N_SIM + 3 - len(partial)
    assert_same_store(read_store(store), full)
    assert sorted(_failures(store)) == sorted(str(p) for p in archive_dir["bad"])


def test_echoes_are_stored_padded_to_500_samples(archive_dir, client, tmp_path: Path) -> None:
    from nimscore.archive import process_archive

    good: list[Path] = archive_dir["good"]  # type: ignore[assignment]
    picked = [*good[:6], good[-1]]  # 500- and 252-sample files, bad times
    store = tmp_path / "echoes.zarr"
    summary = process_archive(
        picked, store, client=client, echoes=True, sound_speed_m_s=1450.0, progress=False
    )
    assert summary["processed"] == len(picked)
    stored = read_store(store)
    for path in picked:
        want = _expected(path, 1450.0)
        got = stored[str(path)]
        n = want["echoes"].shape[1]
        np.testing.assert_array_equal(got["echoes"][:, :n], want["echoes"])
        assert not got["echoes"][:, n:].any()
        assert got["echoes"].shape[1] == 500  # the 852's most samples a ping, 252 padded
        np.testing.assert_array_equal(got["range_m"], want["range_m"])


def test_workers_writing_regions_that_share_chunks_lose_nothing(
    archive_dir, client, tmp_path: Path
) -> None:
    """60 one-file regions, all in the first chunk, written by 2 workers at once."""
    from nimscore.archive.regions import predict_pings, process_region
    from nimscore.archive.store import N_RANGE_SAMPLES, PING_CHUNK

    good: list[Path] = archive_dir["good"]  # type: ignore[assignment]
    sims = good[:60]
    path = tmp_path / "shared.zarr"
    with ArchiveStore(path) as s:
        regions = [s.reserve([str(p)], [predict_pings(p)]) for p in sims]
        assert regions[-1].ping_stop <= PING_CHUNK  # every region shares chunk 0
        futures = [
            client.submit(
                process_region, r, TaskSettings(), os.path.abspath(s.path), N_RANGE_SAMPLES,
                PING_CHUNK, pure=False,
            )
            for r in regions
        ]  # fmt: skip
        outcomes = client.gather(futures)
        assert s.commit(list(zip(regions, outcomes, strict=True))) == len(sims)
    stored = read_store(path)
    for p in sims:
        want = _expected(p)
        for name in ("range_m", "range_index", "device_range_m", "ping_time"):
            np.testing.assert_array_equal(stored[str(p)][name], want[name], err_msg=p.name)


def test_the_same_bytes_twice_get_one_copy_of_pings_and_a_duplicate_row(
    archive_dir, client, tmp_path: Path
) -> None:
    from nimscore.archive import open_archive, process_archive

    good: list[Path] = archive_dir["good"]  # type: ignore[assignment]
    twin = Path(shutil.copy(good[3], tmp_path / "twin.852"))
    store = tmp_path / "dup.zarr"
    summary = process_archive([good[3], twin, good[4]], store, client=client, progress=False)
    assert (summary["processed"], summary["duplicates"], summary["failed"]) == (2, 1, 0)
    ds = open_archive(store)
    assert list(ds["status"].values) == ["done", "duplicate", "done"]
    assert ds["error"].values[1] == f"same bytes as {good[3]}"
    want = [_expected(good[3])["range_m"], _expected(good[4])["range_m"]]
    np.testing.assert_array_equal(ds["range_m"].values, np.concatenate(want))
    again = process_archive([good[3], twin, good[4]], store, client=client, progress=False)
    assert (again["processed"], again["skipped"]) == (0, 3)


# -- the command line and the imports ---------------------------------------------------


def test_api_refuses_conflicting_arguments(tmp_path: Path) -> None:
    from nimscore.archive import process_archive
    from nimscore.errors import InputError

    store = tmp_path / "s.zarr"
    with pytest.raises(InputError, match="scheduler"):
        process_archive([], store, client=object(), scheduler="tcp://h:1")
    with pytest.raises(InputError, match="workers"):
        process_archive([], store, workers=2, scheduler="tcp://h:1")
    with pytest.raises(InputError, match="workers"):
        process_archive([], store, workers=0)
    with pytest.raises(InputError, match="sound_speed"):
        process_archive([], store, sound_speed_m_s=900.0)
    with pytest.raises(InputError, match="water_temp"):
        process_archive([], store, sound_speed_m_s=1450.0, water_temp_c=10.0)
    with pytest.raises(InputError, match="water_temp"):
        process_archive([], store, water_temp_c=120.0)
    assert not store.exists()


def test_water_temperature_and_names_that_look_like_patterns(
    archive_dir, client, tmp_path: Path
) -> None:
    from nimscore.archive import open_archive, process_archive
    from nimscore.sound import fresh_water_sound_speed

    good: list[Path] = archive_dir["good"]  # type: ignore[assignment]
    odd = Path(shutil.copy(good[0], tmp_path / "lake[1].852"))  # a glob would miss it
    summary = process_archive([odd], tmp_path / "t.zarr", client=client, water_temp_c=8.0)
    assert summary["processed"] == 1
    ds = open_archive(tmp_path / "t.zarr")
    c = fresh_water_sound_speed(8.0)
    assert ds["path"].values[0] == str(odd)
    assert ds["sound_speed_source"].values[0] == "water temperature 8 degC (Marczak 1997)"
    assert ds["sound_speed_m_s"].values[0] == c
    np.testing.assert_array_equal(ds["range_m"].values, _expected(good[0], c)["range_m"])


def test_cli_usage_errors_exit_2(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from nimscore.cli import main

    assert main(["archive", str(tmp_path / "*.852"), "--out", str(tmp_path / "s.zarr")]) == 2
    assert "no file matches" in caplog.text
    with pytest.raises(SystemExit) as exc:
        main(["archive", "x.852", "--out", "s.zarr", "--workers", "2", "--scheduler", "tcp://h:1"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["archive", "x.852", "--out", "s.zarr", "--preset", "fast"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["archive", "x.852", "--out", "s.zarr", "--sound-speed", "1450", "--water-temp", "9"])
    assert exc.value.code == 2


def test_cli_completes_with_failures_listed_and_exit_0(archive_dir, tmp_path: Path) -> None:
    folder: Path = archive_dir["folder"]  # type: ignore[assignment]
    files = [*sorted(folder.glob("sim-000*.852")), *archive_dir["bad"]]  # type: ignore[misc]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    store = tmp_path / "cli.zarr"
    run = subprocess.run(
        [sys.executable, "-m", "nimscore", "archive", *map(str, files), "--out", str(store),
         "--workers", "2", "--sound-speed", "1480"],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "10 stored" in run.stdout and "2 failed" in run.stdout
    assert failures_csv_path(store) in run.stdout
    stored = read_store(store)
    np.testing.assert_array_equal(
        stored[str(files[0])]["range_m"], _expected(files[0], 1480.0)["range_m"]
    )


def test_importing_nimscore_loads_no_dask_zarr_or_xarray() -> None:
    code = (
        "import sys\n"
        "import nimscore, nimscore.archive, nimscore.cli, nimscore.archive.store\n"
        "extras = ('dask', 'distributed', 'zarr', 'xarray')\n"
        "loaded = sorted(m for m in extras if m in sys.modules)\n"
        "assert not loaded, loaded\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr


def test_a_run_on_a_client_that_is_not_the_default_one(
    archive_dir, client, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A notebook with two clients: the run uses the one it is given, for its results
    (as_completed on that client's loop) and for the chunk locks of the calling process."""
    import threading

    from dask.distributed import Client, LocalCluster, default_client

    from nimscore.archive import process_archive
    from nimscore.archive import run as archive_run
    from nimscore.archive.regions import Region, chunk_locks, lock_name

    monkeypatch.setattr(archive_run, "TASK_MAX_FILES", 1)  # a task per file: many results
    good: list[Path] = archive_dir["good"]  # type: ignore[assignment]
    picked = good[:24]
    store = tmp_path / "other.zarr"
    with (
        LocalCluster(n_workers=1, processes=True, dashboard_address=None) as other_cluster,
        Client(other_cluster) as other,
    ):
        assert default_client() is other and other.loop is not client.loop
        out: dict[str, object] = {}

        def run() -> None:
            try:
                out["summary"] = process_archive(picked, store, client=client, progress=False)
            except BaseException as exc:  # reported below
                out["error"] = exc

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        thread.join(120.0)
        assert not thread.is_alive(), "the run hung on the default client's loop"
        assert "error" not in out, out
        assert out["summary"]["processed"] == len(picked)  # type: ignore[index]
        stored = read_store(store)
        for path in picked:
            np.testing.assert_array_equal(stored[str(path)]["range_m"], _expected(path)["range_m"])

        # The calling process's chunk locks are on the given client's scheduler.
        def held(dask_scheduler) -> list[str]:  # type: ignore[no-untyped-def]
            ext = dask_scheduler.extensions["semaphores"]
            return [name for name, leases in ext.leases.items() if leases]

        region = Region(0, 0, ("x",), (10,))
        with chunk_locks(str(store), region, 65536, client):
            assert lock_name(str(store), 0) in client.run_on_scheduler(held)
            assert lock_name(str(store), 0) not in other.run_on_scheduler(held)
        # Rule (chunk_locks): a region's end is its last ping, ping_stop - 1: a region
        # ending on a chunk boundary holds its own chunks' locks, not the next chunk's.
        for start, size, chunks in ((0, 10, [0]), (10, 10, [1]), (5, 10, [0, 1])):
            with chunk_locks(str(store), Region(start, 0, ("x",), (size,)), 10, client):
                names = set(client.run_on_scheduler(held))
            assert names == {lock_name(str(store), k) for k in chunks}, (start, size)


def test_a_region_is_a_frozen_value() -> None:
    """Rule (Region): a task's region is a frozen value: its fields cannot be changed
    after the run planned it (a task and its retry write the same rows), and two equal
    regions hash alike; it has one slot count per file (else an InputError)."""
    import dataclasses

    from nimscore.archive.regions import Region

    region = Region(4, 2, ("a.852", "b.852"), (3, 4))
    with pytest.raises(dataclasses.FrozenInstanceError):
        region.ping_start = 0  # type: ignore[misc]
    assert hash(region) == hash(Region(4, 2, ("a.852", "b.852"), (3, 4)))
    assert (region.n_slots, region.ping_stop) == (7, 11)
    from nimscore.errors import InputError

    with pytest.raises(InputError, match="2 slot counts for 1 files") as info:
        Region(0, 0, ("a.852",), (3, 4))
    assert info.value.argument == "slots"


def test_a_region_ending_at_the_arrays_last_row_fits(tmp_path: Path) -> None:
    """Rule (regions._array): a region may end exactly at an array's last row (stop ==
    rows); one row further is refused, naming the rows; region_columns takes one result
    per file of the region, no fewer."""
    import zarr

    from nimscore.archive import regions
    from nimscore.archive.regions import Region, region_columns

    store = str(tmp_path / "s.zarr")
    zarr.open_array(os.path.join(store, "range_m"), mode="w", shape=(10,), dtype="f4")
    regions._OPEN.pop(store, None)
    try:
        assert regions._array(store, "range_m", 10).shape == (10,)
        regions._OPEN.pop(store, None)
        with pytest.raises(RuntimeError, match="10 rows, a region needs 11"):
            regions._array(store, "range_m", 11)
    finally:
        regions._OPEN.pop(store, None)
    with pytest.raises(ValueError, match="zip"):
        region_columns(Region(0, 0, ("a.852", "b.852"), (3, 4)), [None], False, 500)
    # Rule (write_region): a region of one slot is written (the last row here); one of
    # none writes nothing and opens no array (its store need not have them)
    try:
        regions.write_region(store, Region(9, 0, ("a.852",), (1,)), {"range_m": np.ones(1)}, 10)
        assert zarr.open_array(os.path.join(store, "range_m"), mode="r")[9] == 1.0
        regions.write_region(str(tmp_path / "none.zarr"), Region(3, 0, ("b.852",), (0,)),
                             {"range_m": np.ones(0)}, 10)  # fmt: skip
        assert not (tmp_path / "none.zarr").exists()
    finally:
        regions._OPEN.pop(store, None)


def test_a_process_with_a_dask_client_counts_as_on_dask(client) -> None:
    """Rule (regions._on_dask): a process that has a Dask client (the default one here)
    takes the chunk locks, as a worker does (other processes may write the store); one
    where distributed cannot be imported does not."""
    import subprocess
    import sys

    from nimscore.archive.regions import _on_dask

    assert _on_dask()
    code = (
        "import sys; sys.modules['distributed'] = None\n"
        "from nimscore.archive.regions import _on_dask\n"
        "print(_on_dask())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)},
    )  # fmt: skip
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr


def test_expand_paths_globs_recursively_and_keeps_names_as_given(tmp_path: Path) -> None:
    """Rule (expand_paths): ``**`` in a pattern descends into every folder level; a
    pattern's matches are sorted, folders left out, other non-files (a FIFO) kept for
    the run to refuse; a plain string, bytes or Path is one file even with glob
    characters; duplicates go, the first place kept."""
    from nimscore.archive.run import expand_paths

    for rel in ("a.852", "x/b.852", "x/y/c.852", "x/y/z/d.852"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_bytes(b"")
    (tmp_path / "x" / "folder.852").mkdir()
    os.mkfifo(tmp_path / "x" / "pipe.852")
    found = expand_paths(str(tmp_path / "**" / "*.852"))
    rel = [os.path.relpath(p, tmp_path) for p in found]
    assert rel == ["a.852", "x/b.852", "x/pipe.852", "x/y/c.852", "x/y/z/d.852"]
    odd = tmp_path / "c[1].852"
    again = expand_paths([tmp_path / "a.852", os.fsencode(odd), str(tmp_path / "a.852")])
    assert again == [str(tmp_path / "a.852"), str(odd)]


def test_a_run_shows_its_progress_unless_told_not_to(
    archive_dir: dict[str, object], client: object, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Rule (process_archive, progress): by default a run shows nimscore's progress (off a
    terminal: "archive" log lines at each tenth); progress=False shows none."""
    from nimscore.archive import process_archive

    good: list[Path] = archive_dir["good"]  # type: ignore[assignment]
    seen = []
    for i, kwargs in enumerate(({}, {"progress": False})):
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="nimscore"):
            process_archive(good[:2], tmp_path / f"s{i}.zarr", client=client, **kwargs)
        seen.append([r for r in caplog.records if r.getMessage().startswith("archive")])
    assert len(seen[0]) > 0 and seen[1] == []


def test_a_run_with_nothing_new_reports_zero_of_everything_but_skipped(
    archive_dir: dict[str, object], client: object, tmp_path: Path
) -> None:
    """Rule (process_archive's summary): a run counts only what it adds: into a store
    holding one file, a run over it and one more reports 1 skipped, 1 processed and the
    new file's pings alone; a run over files the store already holds skips them all and
    reports 0 processed, pings, bytes, duplicates and failures."""
    from nimscore.archive import process_archive

    good: list[Path] = archive_dir["good"]  # type: ignore[assignment]
    store = tmp_path / "again.zarr"
    first = process_archive(good[:1], store, client=client, progress=False)
    second = process_archive(good[:2], store, client=client, progress=False)
    n_pings = {p: len(v["range_m"]) for p, v in read_store(store).items()}  # type: ignore[arg-type]
    assert first["pings"] == n_pings[str(good[0])] and first["bytes"] > 0
    assert (second["skipped"], second["processed"]) == (1, 1)
    assert second["pings"] == n_pings[str(good[1])]
    again = process_archive(good[:2], store, client=client, progress=False)
    counts = {
        k: again[k] for k in ("skipped", "processed", "pings", "bytes", "duplicates", "failed")
    }
    assert counts == {
        "skipped": 2,
        "processed": 0,
        "pings": 0,
        "bytes": 0,
        "duplicates": 0,
        "failed": 0,
    }
