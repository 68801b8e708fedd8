"""The mutation job's own logic (tools/mutants.py, tools/mutants_fork.py), on synthetic
inputs: the ``--since`` diff parser, the Python line mutator, the equivalents list,
cargo-mutants' outcomes, the report, and the fork plugin run for real (a pytest subprocess)
over a small package made here. Nothing here runs cargo-mutants or mutates nimscore."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parent.parent / "tools" / "mutants.py"


@pytest.fixture(scope="module")
def mutants():
    spec = importlib.util.spec_from_file_location("nimscore_tools_mutants", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look the module up
    spec.loader.exec_module(module)
    return module


DIFF = """\
diff --git a/python/nimscore/a.py b/python/nimscore/a.py
index 1111111..2222222 100644
--- a/python/nimscore/a.py
+++ b/python/nimscore/a.py
@@ -3 +3 @@ def f(x):
-    return x < 1
+    return x <= 1
@@ -10,0 +11,3 @@ def g():
+    a = 1
+    b = 2
+    c = 3
@@ -20,2 +23,0 @@ def h():
-    gone = 1
-    gone = 2
diff --git a/python/nimscore/old.py b/python/nimscore/old.py
deleted file mode 100644
--- a/python/nimscore/old.py
+++ /dev/null
@@ -1,2 +0,0 @@
-x = 1
-y = 2
diff --git a/rust/src/echo/cluster.rs b/rust/src/echo/cluster.rs
--- a/rust/src/echo/cluster.rs
+++ b/rust/src/echo/cluster.rs
@@ -19,2 +19,2 @@ pub fn cluster_1d
-a
-b
+c
+d
"""


def test_since_diff_parser_takes_the_new_lines_of_each_hunk(mutants):
    lines = mutants.changed_lines(DIFF)
    # one changed line; three added after old line 10; a pure deletion touches no new line
    assert lines["python/nimscore/a.py"] == {3, 11, 12, 13}
    assert "python/nimscore/old.py" not in lines  # deleted: nothing left to mutate
    assert lines["rust/src/echo/cluster.rs"] == {19, 20}


SOURCE = '''\
"""Doc: a < b and c."""
__all__ = ["f"]


def f(x: int = 3) -> bool:
    # a comment: x < 2
    y = x + 1
    if x < 2 and y >= 0:
        return max(x, y) == 4
    return "a < b" != "c"  # pragma: no mutate
'''


def test_python_mutator_operators_and_what_it_leaves_alone(mutants, tmp_path):
    src = tmp_path / "m.py"
    src.write_text(SOURCE)
    found = {(m.line, m.mutation) for m in mutants.python_mutants(src)}
    assert found == {
        (5, "`3` -> `4`"),  # default value; the annotations are left alone
        (7, "`+` -> `-`"),
        (7, "`1` -> `2`"),
        (7, "drop `+ 1`"),
        (8, "`<` -> `<=`"),
        (8, "`2` -> `3`"),
        (8, "`and` -> `or`"),
        (8, "`>=` -> `>`"),
        (8, "`0` -> `1`"),
        (9, "`max` -> `min`"),
        (9, "`==` -> `!=`"),
        (9, "`4` -> `5`"),
    }
    drop = next(m for m in mutants.python_mutants(src) if m.mutation == "drop `+ 1`")
    assert "    y = x\n" in drop.text
    assert src.read_text() == SOURCE  # listing mutants never writes the file


def test_python_mutator_keeps_to_the_changed_lines(mutants, tmp_path):
    src = tmp_path / "m.py"
    src.write_text(SOURCE)
    assert {m.line for m in mutants.python_mutants(src, {9})} == {9}
    assert mutants.python_mutants(src, set()) == []


def test_equivalents_match_file_line_text_and_mutation(mutants, tmp_path):
    m = mutants.Mutant("python/nimscore/a.py", 8, "if x < 2 and y >= 0:", "`>=` -> `>`")
    entry = {"file": m.file, "line": "  if x < 2 and y >= 0:  ", "mutation": "`>=` -> `>`",
             "reason": "r"}  # fmt: skip
    assert mutants.is_equivalent(m, [entry])
    assert not mutants.is_equivalent(m, [{**entry, "mutation": "`<` -> `<=`"}])
    assert not mutants.is_equivalent(m, [{**entry, "line": "if x < 3 and y >= 0:"}])
    bad = tmp_path / "eq.toml"
    bad.write_text('[[equivalent]]\nfile = "a.py"\nline = "x"\nmutation = "m"\n')
    with pytest.raises(SystemExit, match="reason"):
        mutants.load_equivalents(bad)


def test_an_equivalent_with_an_occurrence_names_one_of_a_lines_equal_mutations(mutants, tmp_path):
    """Rule (occurrence): the same mutation twice on a line is numbered from the left; an
    entry with ``occurrence`` marks that one only, one without it marks all of them."""
    src = tmp_path / "m.py"
    src.write_text("def f(a, b):\n    return (a - 1, b - 2)\n")
    minus = [m for m in mutants.python_mutants(src) if m.mutation == "`-` -> `+`"]
    assert [m.occurrence for m in minus] == [1, 2]
    assert "(a + 1, b - 2)" in minus[0].text and "(a - 1, b + 2)" in minus[1].text
    assert [m.label for m in minus] == ["`-` -> `+`", "`-` -> `+` (#2)"]
    entry = {"file": minus[0].file, "line": minus[0].source_line, "mutation": "`-` -> `+`",
             "reason": "r"}  # fmt: skip
    assert [mutants.is_equivalent(m, [entry]) for m in minus] == [True, True]
    assert [mutants.is_equivalent(m, [{**entry, "occurrence": 2}]) for m in minus] == [
        False, True
    ]  # fmt: skip


def _outcome(summary, line, name):
    return {
        "scenario": {
            "Mutant": {
                "file": "rust/src/echo/cluster.rs",
                "span": {"start": {"line": line, "column": 1}},
                "name": name,
            }
        },
        "summary": summary,
        "phase_results": [{"phase": "Build", "duration": 1.5}, {"phase": "Test", "duration": 2}],
    }


def test_cargo_mutants_outcomes_become_the_same_table(mutants):
    data = {
        "outcomes": [
            {"scenario": "Baseline", "summary": "Success", "phase_results": []},
            _outcome("CaughtMutant", 19, "rust/src/echo/cluster.rs:19:22: replace || with &&"),
            _outcome("MissedMutant", 19, "rust/src/echo/cluster.rs:19:61: replace > with >="),
            _outcome("Timeout", 20, "rust/src/echo/cluster.rs:20:19: replace += with *="),
            _outcome("Unviable", 12, "rust/src/echo/cluster.rs:12:5: replace f with ()"),
        ]
    }
    results = mutants.parse_cargo_mutants(data, "echo", [])
    assert [r.outcome for r in results] == ["killed", "survived", "timeout", "unviable"]
    assert results[1].mutant.mutation == "replace > with >="
    assert results[1].mutant.line == 19 and results[1].seconds == 3.5

    run = _run_record("tools/mutants.sh --module echo", "2026-01-01 00:00 UTC")
    halves = [("echo", "rust"), ("grid", "python")]
    report = mutants.render(mutants.sections_of(results, halves[:1], run), halves)
    assert "**partial**: not run: grid (python)" in report
    assert "* command: `tools/mutants.sh --module echo`" in report and "* commit: abc" in report
    row = "| echo | rust | `rust/src/echo/cluster.rs` | 4 | 1 | 1 | 1 | 0 | 1 | 0 | 50.0 % |"
    assert row in report
    assert "`rust/src/echo/cluster.rs:19` replace > with >=" in report
    assert "`rust/src/echo/cluster.rs:20` replace += with *= (timeout)" in report

    twice = {"outcomes": [
        _outcome("MissedMutant", 19, "rust/src/echo/cluster.rs:19:61: replace > with >="),
        _outcome("MissedMutant", 19, "rust/src/echo/cluster.rs:19:22: replace > with >="),
    ]}  # fmt: skip
    twice["outcomes"][0]["scenario"]["Mutant"]["span"]["start"]["column"] = 61
    twice["outcomes"][1]["scenario"]["Mutant"]["span"]["start"]["column"] = 22
    got = mutants.parse_cargo_mutants(twice, "echo", [])
    assert [r.mutant.occurrence for r in got] == [2, 1]  # ranked by column, not by order


def _run_record(command, date, **extra):
    return {"command": command, "commit": "abc", "date": date, "seconds": 60.0, "notes": "",
            "narrowed": "", **extra}  # fmt: skip


def _result(mutants, module, tool, file, line, outcome):
    m = mutants.Mutant(file, line, f"x = {line}", "`<` -> `<=`")
    return mutants.Result(module, tool, m, outcome)


def test_merge_keeps_the_module_halves_a_run_did_not_run_each_with_its_own_run(mutants, tmp_path):
    halves = {("echo", "rust"): ["e.rs"], ("grid", "python"): ["g.py"], ("grid", "rust"): ["g.rs"]}
    first = [
        _result(mutants, "echo", "rust", "e.rs", 1, "killed"),
        _result(mutants, "grid", "python", "g.py", 2, "survived"),
        _result(mutants, "grid", "rust", "g.rs", 3, "killed"),
    ]
    run1 = _run_record("tools/mutants.sh", "2026-01-01 00:00 UTC")
    saved = tmp_path / "mutation.json"
    saved.write_text(json.dumps({"sections": mutants.sections_of(first, list(halves), run1)}))
    report1 = mutants.render(json.loads(saved.read_text())["sections"], halves)
    assert "* full: every module" in report1 and "`g.py:2` `<` -> `<=`: `x = 2`" in report1

    # The grid's Python half again, its survivor now killed: echo and grid's Rust half stay.
    run2 = _run_record("tools/mutants.sh --module grid --python-only", "2026-01-02 00:00 UTC")
    again = [_result(mutants, "grid", "python", "g.py", 2, "killed")]
    sections = mutants.merged(saved, mutants.sections_of(again, [("grid", "python")], run2), halves)
    assert list(sections) == ["echo/rust", "grid/python", "grid/rust"]
    assert sections["grid/python"]["run"] == run2 and sections["echo/rust"]["run"] == run1
    report = mutants.render(sections, halves)
    assert "* 2 runs, merged (`--merge`, `--combine`" in report
    assert "* full: every module" in report
    assert "| 2 | `tools/mutants.sh --module grid --python-only` | abc |" in report
    assert "| **grid** | | **all** | **2** | **2** | **0** |" in report
    assert "`g.py:2`" not in report

    # A saved half whose files are no longer the map's is dropped, so reported as not run.
    moved = {**halves, ("echo", "rust"): ["e.rs", "e2.rs"]}
    sections = mutants.merged(saved, {}, moved)
    assert "echo/rust" not in sections
    assert "**partial**: not run: echo (rust)" in mutants.render(sections, moved)
    # A narrowed run says so, and so does a budget that left mutants unrun.
    run3 = _run_record("tools/mutants.sh --since HEAD~1", "2026-01-03 00:00 UTC",
                       narrowed="only lines changed since `HEAD~1`")  # fmt: skip
    unrun = [_result(mutants, "grid", "python", "g.py", 2, "not run")]
    one = mutants.sections_of(unrun, [("grid", "python")], run3)
    text = mutants.render(one, [("grid", "python")])
    assert "narrowed to some lines or files (only lines changed since `HEAD~1`)" in text
    assert "1 mutants not run (--budget)" in text
    saved.write_text("not json")
    with pytest.raises(SystemExit, match="not a report's sections file"):
        mutants.merged(saved, {}, halves)


def test_combine_writes_one_report_from_runs_made_apart(mutants, tmp_path, monkeypatch):
    """--combine runs nothing: the report of every module half the given .json files hold,
    a later file's half replacing an earlier's."""
    scope = mutants.load_scope()
    halves = mutants.halves_of(scope)
    (echo_rs, *_) = halves[("echo", "rust")]
    grid_py = halves[("grid", "python")][0]
    run1 = _run_record("tools/mutants.sh --module echo", "2026-01-01 00:00 UTC")
    run2 = _run_record("tools/mutants.sh --module grid", "2026-01-02 00:00 UTC")
    run3 = _run_record("tools/mutants.sh --module grid --python-only", "2026-01-03 00:00 UTC")
    files = [halves[("echo", "rust")], [grid_py]]
    a = mutants.sections_of(
        [_result(mutants, "echo", "rust", f, 1, "killed") for f in files[0]]
        + [_result(mutants, "grid", "python", grid_py, 2, "survived")],
        [("echo", "rust")], run1,
    )  # fmt: skip
    a.update(mutants.sections_of(
        [_result(mutants, "grid", "python", grid_py, 2, "survived")], [("grid", "python")], run2
    ))  # fmt: skip
    b = mutants.sections_of(
        [_result(mutants, "grid", "python", grid_py, 2, "killed")], [("grid", "python")], run3
    )
    (tmp_path / "a.json").write_text(json.dumps({"sections": a}))
    (tmp_path / "b.json").write_text(json.dumps({"sections": b}))
    out = tmp_path / "all.md"
    args = ["--combine", str(tmp_path / "a.json"), "--combine", str(tmp_path / "b.json")]
    assert mutants.main([*args, "--out", str(out)]) == 0
    report = out.read_text()
    saved = json.loads(out.with_suffix(".json").read_text())["sections"]
    assert sorted(saved) == ["echo/rust", "grid/python"]
    assert saved["grid/python"]["run"] == run3 and saved["echo/rust"]["run"] == run1
    assert "* 2 runs, merged (`--merge`, `--combine`" in report
    assert "**partial**: not run:" in report
    assert f"`{echo_rs}`" in report and f"`{grid_py}:2`" not in report
    with pytest.raises(SystemExit, match="no such file"):
        mutants.main(["--combine", str(tmp_path / "none.json"), "--out", str(out)])


def test_a_file_left_mutated_by_a_killed_run_is_restored(mutants, tmp_path, monkeypatch):
    monkeypatch.setattr(mutants, "ROOT", tmp_path)
    monkeypatch.setattr(mutants.tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    target = tmp_path / "pkg" / "m.py"
    target.parent.mkdir()
    target.write_text("x = 2\n")  # the mutant a SIGKILL left behind
    mutants._journal("pkg/m.py").write_text("x = 1\n")
    assert mutants.restore_from_journal() == ["pkg/m.py"]
    assert target.read_text() == "x = 1\n"
    assert list(mutants._journal_dir().iterdir()) == []


_TOOLS = _PATH.parent

CALC = """\
LIMIT = 10


class Box:
    size = 3


def clamp(x):
    if x > LIMIT:
        return LIMIT
    return x


def spin(n):
    i = 0
    while i < n:
        i += 1
    return i


def unused(x):
    return x + 1


def double(x):
    return 2 * x
"""

CALC_TESTS = """\
import pytest

from pkg.calc import Box, clamp, double, spin


@pytest.fixture(scope="session")
def doubled():
    return double(21)


def test_doubled(doubled):
    assert doubled == 42


def test_clamp():
    assert clamp(11) == 10 and clamp(10) == 10 and clamp(3) == 3


def test_spin():
    assert spin(5) == 5


def test_box():
    assert Box.size == 3
"""


OTHER = "def triple(x):\n    return 3 * x\n"
OTHER_TESTS = "from pkg.other import triple\n\n\ndef test_triple():\n    assert triple(2) == 6\n"


def _run_plugin(tmp_path, job, args, timeout):
    """Run pytest with the fork plugin on ``job`` in ``tmp_path``; the result records."""
    (tmp_path / "job.json").write_text(json.dumps(job))
    env = dict(os.environ)
    env["NIMSCORE_MUTANTS_JOB"] = str(tmp_path / "job.json")
    env["PYTHONPATH"] = os.pathsep.join([str(_TOOLS), str(tmp_path)])
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "mutants_fork",
         *args],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=timeout,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return [json.loads(ln) for ln in (tmp_path / "results.jsonl").read_text().splitlines()]


def _mutate(text, old, new):
    assert text.count(old) == 1
    return text.replace(old, new)


def _package(tmp_path, module, text, tests):
    """``pkg/<module>.py`` holding ``text`` under ``tmp_path``, and the test files
    ``tests`` (name -> text) beside it; the module's path."""
    pkg = tmp_path / "pkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    source = pkg / f"{module}.py"
    source.write_text(text)
    for name, body in tests.items():
        (tmp_path / name).write_text(body)
    return source


def _job(tmp_path, sources, factor, floor, **extra):
    """The plugin's job file contents: results, logs and traces under ``tmp_path``."""
    return {
        "root": str(tmp_path),
        "results": str(tmp_path / "results.jsonl"),
        "workdir": str(tmp_path),
        "timeout_factor": factor,
        "timeout_floor": floor,
        **extra,
        "sources": sources,
    }


def test_fork_plugin_judges_each_kind_of_mutant_and_restores_the_file(tmp_path):
    """One pytest process, one collection: a function-body mutant (forked, only the test
    that ran the line), a module constant (patched into the live module), a class body
    (a fresh interpreter), a loop that no longer ends (timeout), a line no test runs
    (survives without a test), a mutant with the original's bytecode (equivalent), and a
    function only a cached session fixture runs (the fixture is set up again)."""
    calc = _package(tmp_path, "calc", CALC, {"test_calc.py": CALC_TESTS})
    cases = [
        ("if x > LIMIT:", "if x < LIMIT:", "killed", "fork"),
        ("LIMIT = 10", "LIMIT = 11", "killed", "fork, module value"),
        ("size = 3", "size = 4", "killed", "fresh (class body)"),
        ("i += 1", "i -= 1", "timeout", "fork"),
        ("return x + 1", "return x - 1", "survived", "fork"),
        ("return x + 1", "return x +  1", "equivalent", "same bytecode"),
        ("return 2 * x", "return 3 * x", "killed", "fork"),
    ]
    lines = CALC.splitlines()
    job = _job(tmp_path, [], 2.0, 1.0)
    source = {
        "source": str(calc),
        "fresh_cmd": [sys.executable, "-m", "pytest", "-x", "-q", "test_calc.py"],
        "mutants": [
            {"line": next(i for i, ln in enumerate(lines, 1) if old in ln), "text": text}
            for (old, new, _, _), text in zip(
                cases, [_mutate(CALC, old, new) for old, new, _, _ in cases], strict=True
            )
        ],
    }
    # A second file with its own test: one worker, one collection and one baseline for both.
    other = _package(tmp_path, "other", OTHER, {"test_other.py": OTHER_TESTS})
    job["sources"] = [
        source,
        {
            "source": str(other),
            "fresh_cmd": [sys.executable, "-m", "pytest", "-x", "-q", "test_other.py"],
            "mutants": [{"line": 2, "text": _mutate(OTHER, "3 * x", "4 * x")}],
        },
    ]
    records = _run_plugin(tmp_path, job, ["test_calc.py", "test_other.py"], timeout=120)
    base, *rest, last = records
    assert base["tests"] == 5 and base["spawning"] == 0
    assert [r["file"] for r in rest] == [0] * len(cases)
    assert (last["file"], last["outcome"], last["tests"]) == (1, "killed", 1)
    assert other.read_text() == OTHER
    assert [(r["outcome"], r["mode"]) for r in rest] == [(o, m) for _, _, o, m in cases]
    assert rest[0]["tests"] == 1  # only test_clamp runs clamp's line
    assert rest[4]["tests"] == 0  # no test runs unused()
    # double() runs only in a session fixture, set up once, unmutated, before the forks:
    # the fork that mutates it sets the fixture up again.
    assert rest[6]["tests"] == 1
    assert calc.read_text() == CALC  # put back after every mutant


SERVED = """\
def answer():
    return 41 + 1


def sizes():
    return [1, 2]


def offset(x):
    \"\"\"
    >>> offset(1) >= 0
    True
    \"\"\"
    return x + 1
"""

SERVED_TESTS = """\
import subprocess
import sys

import pytest


@pytest.fixture(scope="module")
def server():
    # A module-scoped fixture that starts a process, as the archive's Dask cluster does:
    # the process imports pkg.served from disk.
    code = "import sys; from pkg.served import answer; sys.stdin.readline(); print(answer())"
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    yield proc
    proc.kill()
    proc.wait()


def test_first(server):
    assert server.poll() is None


def test_served(server):
    out, _ = server.communicate("go\\n", timeout=30)
    assert out.strip() == "42"
"""

PARAM_TESTS = """\
import sys
import time

import pytest

from pkg.served import sizes


@pytest.mark.parametrize("n", sizes())
def test_sizes(n):
    assert n in (1, 2)


def test_hangs_when_traced():
    if sys.gettrace() is not None:
        time.sleep(60)
"""


def test_fork_plugin_restarts_a_fixture_that_spawns_and_narrows_a_collected_line(tmp_path):
    """A module-scoped fixture whose setup started a process is not reused by the forks
    (its process holds the unmutated code, and answers once): each fork sets it up again,
    and the process it starts imports the mutated file. A line run while the tests are
    collected (a parametrize list) is judged by a fresh pytest over only the test file
    that collects it (and the tests that run it): test_served.py is not in that run. A
    test that hangs under the tracer is interrupted, and counted as one to always run."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    served = pkg / "served.py"
    served.write_text(SERVED)
    (tmp_path / "test_served.py").write_text(SERVED_TESTS)
    (tmp_path / "test_param.py").write_text(PARAM_TESTS)
    tests = ["test_served.py", "test_param.py"]
    job = {
        "root": str(tmp_path),
        "results": str(tmp_path / "results.jsonl"),
        "workdir": str(tmp_path),
        "timeout_factor": 3.0,
        "timeout_floor": 20.0,
        "traced_test_timeout": 2.0,
        "sources": [
            {
                "source": str(served),
                "fresh_cmd": [sys.executable, "-m", "pytest", "-x", "-q", *tests],
                "fresh_base": [sys.executable, "-m", "pytest", "-x", "-q"],
                "mutants": [
                    {"line": 2, "text": _mutate(SERVED, "41 + 1", "41 + 2")},
                    {"line": 6, "text": _mutate(SERVED, "[1, 2]", "[1, 3]")},
                    # Only the doctest runs it, and 1 - 1 >= 0 still: it survives. (Re-run
                    # in a fork with the globals doctest cleared, it would fail: killed.)
                    {"line": 14, "text": _mutate(SERVED, "x + 1", "x - 1")},
                ],
            }
        ],
    }
    args = [*tests, "--doctest-modules", "pkg/served.py"]
    base, *rest = _run_plugin(tmp_path, job, args, timeout=300)
    # The fixture's process is a Python child the hook traces: what it ran (answer())
    # counts as the fixture's, so its two tests run only for the mutants of those lines.
    # The test that hangs traced (interrupted after 2 s) runs against every mutant.
    assert base["tests"] == 6 and base["spawning"] == 1
    assert [(r["outcome"], r["mode"]) for r in rest] == [
        ("killed", "fork"),  # the fixture's new process imported 41 + 2
        ("killed", "fresh, the test files that collect it and the tests that run it"),
        ("survived", "fork"),
    ]
    assert rest[0]["tests"] == 3  # the fixture's two tests (its child ran it), the hang
    assert rest[-1]["tests"] == 2  # the doctest, and the test that hung traced
    assert served.read_text() == SERVED


POOLED = """\
from concurrent.futures import ThreadPoolExecutor

# One worker, started by the first submit: as Dask's offload pool, it outlives the tests.
POOL = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pooled")


def offloaded(x):
    return POOL.submit(lambda: x + 1).result(timeout=30)
"""

POOLED_TESTS = (
    "from pkg.pooled import offloaded\n\n\ndef test_offloaded():\n    assert offloaded(1) == 2\n"
)


def test_fork_plugin_resets_a_thread_pool_whose_worker_stayed_in_the_parent(tmp_path):
    """The timed baseline runs the tests in the parent, which starts the pool's one worker
    thread; a fork has no such thread, yet the pool counts it and starts none. Without
    the reset every fork's submit waited out its timeout (the archive's LocalClusters did)."""
    pooled = _package(tmp_path, "pooled", POOLED, {"test_pooled.py": POOLED_TESTS})
    job = _job(tmp_path, [], 3.0, 40.0)
    job["sources"] = [
        {
            "source": str(pooled),
            "fresh_cmd": [sys.executable, "-m", "pytest", "-x", "-q", "test_pooled.py"],
            "mutants": [
                {"line": 8, "text": _mutate(POOLED, "x + 1", "x + 2")},
                {"line": 8, "text": _mutate(POOLED, "timeout=30", "timeout=31")},
            ],
        }
    ]
    base, *rest = _run_plugin(tmp_path, job, ["test_pooled.py"], timeout=200)
    assert base["tests"] == 1
    assert [(r["outcome"], r["mode"]) for r in rest] == [("killed", "fork"), ("survived", "fork")]
    assert pooled.read_text() == POOLED


SLOTTED = """\
from dataclasses import dataclass
from typing import NamedTuple


class Unit(NamedTuple):
    name: str


# A table of a class the mutant's module code makes again, as the codec's REPLY_FIELDS.
UNITS = {"m": Unit("metre")}


@dataclass(frozen=True, slots=True)
class Point:
    x: int


def make(x):
    return Point(x)
"""

SLOTTED_TESTS = """\
import dataclasses

import pytest

from pkg.slotted import make


def test_slotted():
    assert not hasattr(make(1), "__dict__")


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        make(1).x = 2
"""


def test_fork_plugin_judges_a_changed_class_decorator_fresh(tmp_path):
    """A dataclass's ``slots`` or ``frozen`` makes another class, which no in-place patch
    gives the live one: the fork cannot apply it, so a fresh interpreter judges it. It
    was counted survived, as the live class ran the tests unchanged (the 852 codec's
    ReplyHeader slots mutant, whose test does kill it)."""
    slotted = _package(tmp_path, "slotted", SLOTTED, {"test_slotted.py": SLOTTED_TESTS})
    job = _job(tmp_path, [], 3.0, 40.0)
    line = SLOTTED.splitlines().index("@dataclass(frozen=True, slots=True)") + 1
    job["sources"] = [
        {
            "source": str(slotted),
            "fresh_cmd": [sys.executable, "-m", "pytest", "-x", "-q", "test_slotted.py"],
            "mutants": [
                {"line": line, "text": _mutate(SLOTTED, "slots=True", "slots=False")},
                {"line": line, "text": _mutate(SLOTTED, "frozen=True", "frozen=False")},
            ],
        }
    ]
    base, *rest = _run_plugin(tmp_path, job, ["test_slotted.py"], timeout=200)
    assert base["tests"] == 2
    assert [r["outcome"] for r in rest] == ["killed", "killed"]
    assert all(r["mode"] == "fresh (the fork could not apply it)" for r in rest), rest
    assert slotted.read_text() == SLOTTED


def test_patch_module_patches_values_and_refuses_a_class_it_cannot_change(tmp_path):
    """patch_module on a live module: a changed constant is put in (1 value); the same
    code again changes nothing (the NamedTuple table it makes anew is equal, not a
    change: it was patched in before, so a slots mutant had a value to apply and ran on
    the live, unchanged class); a changed dataclass ``slots`` raises (the fork then
    cannot apply it, and a fresh interpreter judges it)."""
    spec = importlib.util.spec_from_file_location("nimscore_tools_fork", _TOOLS / "mutants_fork.py")
    assert spec is not None and spec.loader is not None
    fork = importlib.util.module_from_spec(spec)
    text = SLOTTED + "\nLIMIT = 1\nFIELD = slice(1, 3)\n"
    source = _package(tmp_path, "shaped", text, {})
    sys.path[:0] = [str(_TOOLS), str(tmp_path)]  # the plugin imports its child hook
    try:
        spec.loader.exec_module(fork)
        import pkg.shaped as live

        def code(t):
            return compile(t, str(source), "exec", dont_inherit=True)

        assert fork.patch_module(str(source), code(text)) == 0
        assert fork.patch_module(str(source), code(text.replace("LIMIT = 1", "LIMIT = 2"))) == 1
        assert live.LIMIT == 2
        # a slice (a record layout's field, as layout852's HUNDREDTHS) is a value too
        assert fork.patch_module(str(source), code(text.replace("(1, 3)", "(1, 4)"))) == 2
        assert live.FIELD == slice(1, 4)
        both = text.replace("LIMIT = 1", "LIMIT = 3").replace("slots=True", "slots=False")
        with pytest.raises(ValueError, match="Point"):
            fork.patch_module(str(source), code(both))
    finally:
        sys.path.remove(str(tmp_path))
        sys.path.remove(str(_TOOLS))
        for name in ("pkg.shaped", "pkg"):
            sys.modules.pop(name, None)


CHILD = """\
def triple(x):
    return 3 * x


def square(x):
    return x * x
"""

CHILD_TESTS = """\
import os
import subprocess
import sys


def _run(code, env=None):
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=os.path.dirname(os.path.abspath(__file__)))
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_triple_in_a_child():
    assert _run("from pkg.child import triple; print(triple(2))") == "6"


def test_square_in_a_child_without_the_hook():
    # an environment of its own, without the job's PYTHONPATH: the hook cannot follow it
    env = {"PATH": os.environ.get("PATH", "")}
    assert _run("from pkg.child import square; print(square(3))", env) == "9"
"""


def test_fork_plugin_traces_the_tests_python_children(tmp_path):
    """Rule (tools/mutants_child.py): a test's Python child, started with the job's
    environment, traces the job's files: what it ran is the test's, so the test runs only
    for the mutants of those lines, and kills them. A child the hook cannot follow (an
    environment without it) makes its test run against every mutant."""
    child = _package(tmp_path, "child", CHILD, {"test_child.py": CHILD_TESTS})
    source = {
        "source": str(child),
        "fresh_cmd": [sys.executable, "-m", "pytest", "-x", "-q", "test_child.py"],
        "mutants": [
            {"line": 2, "text": _mutate(CHILD, "3 * x", "4 * x")},
            {"line": 6, "text": _mutate(CHILD, "x * x", "x + x")},
        ],
    }
    job = _job(tmp_path, [source], 3.0, 20.0)
    base, triple, square = _run_plugin(tmp_path, job, ["test_child.py"], timeout=120)
    assert base["always"] == ["test_child.py::test_square_in_a_child_without_the_hook"]
    # triple's line ran in the traced child of test_triple_in_a_child: it is chosen (with
    # the untraced one) and kills; square's ran only in the untraced child: only the
    # untraced test runs it.
    assert (triple["outcome"], triple["tests"]) == ("killed", 2)
    assert (square["outcome"], square["tests"]) == ("killed", 1)
    assert child.read_text() == CHILD
    traces = mutants_child_traces(tmp_path / "child-traces")
    assert [owner for owner, _ in traces] == ["t:test_child.py::test_triple_in_a_child"]
    assert 2 in traces[0][1] and 6 not in traces[0][1]  # file 0's lines 2, not 6


def mutants_child_traces(folder):
    """The (owner, lines) of each child's file, as tools/mutants_child.py reads them."""
    sys.path.insert(0, str(_TOOLS))
    try:
        import mutants_child
    finally:
        sys.path.remove(str(_TOOLS))
    return [(o, lines) for o, lines, _ in mutants_child.read_traces(str(folder)).values()]


def test_which_children_the_hook_can_follow(tmp_path):
    """Rule (mutants_child.popen_traceable): a Python child with the hook in its
    environment is followed; a shell, a launcher, a Python started with -I, -E or -S or
    an environment without the hook is not (its test runs against every mutant); a
    program that runs no Python (an executable without a Python #! line) has nothing to
    follow (None)."""
    sys.path.insert(0, str(_TOOLS))
    try:
        import mutants_child as child
    finally:
        sys.path.remove(str(_TOOLS))
    script = tmp_path / "tool"
    script.write_text("#!/usr/bin/env python3\nprint(1)\n")
    shell = tmp_path / "tool.sh"
    shell.write_text("#!/bin/sh\necho 1\n")
    binary = tmp_path / "prog"
    binary.write_bytes(b"\x7fELF" + bytes(60))
    env = {"PATH": os.environ.get("PATH", ""), child.TRACE_DIR: str(tmp_path),
           "PYTHONPATH": os.pathsep.join([child.HOOK_DIR, "x"])}  # fmt: skip
    bare = {"PATH": env["PATH"]}
    cases = [
        ([sys.executable, "-c", "1"], env, True),
        ([sys.executable, "-B", "-c", "1"], env, True),
        ([sys.executable, "-I", "-c", "1"], env, False),
        ([sys.executable, "-sE", "-c", "1"], env, False),
        ([sys.executable, "-c", "1"], bare, False),
        ([str(script)], env, True),
        ([str(shell)], env, False),
        (["sh", "-c", "python -c 1"], env, False),
        (["timeout", "5", sys.executable, "-c", "1"], env, False),
        ([str(binary)], env, None),
        ([str(tmp_path / "missing")], env, False),
    ]
    for argv, e, want in cases:
        assert child.popen_traceable(argv, {"env": e}, {}) is want, argv
    assert child.popen_traceable("python3 -c 1", {"shell": True, "env": env}, {}) is False


def test_the_report_shows_paths_outside_the_tree_by_name(tmp_path):
    """A report names its command as the repository sees it: an --out or an outcomes file
    outside the tree (a scratch folder of this machine) by its file name alone."""
    outcomes = tmp_path / "scratch" / "grid.json"
    outcomes.parent.mkdir()
    outcomes.write_text(json.dumps({"outcomes": []}))
    out = tmp_path / "scratch" / "report.md"
    argv = ["--module", "grid", "--rust-only", f"--rust-outcomes={outcomes}", "--out", str(out)]
    # a process of its own: main() holds the job's lock until its process ends
    run = subprocess.run(
        [sys.executable, str(_TOOLS / "mutants.py"), *argv], capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    text = out.read_text()
    want = "`tools/mutants.sh --module grid --rust-only --rust-outcomes=grid.json --out report.md`"
    assert want in text and str(tmp_path) not in text
    assert str(tmp_path) not in out.with_suffix(".json").read_text()
