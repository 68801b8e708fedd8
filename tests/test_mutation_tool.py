"""The mutation job's own logic (tools/mutants.py), on synthetic inputs: the ``--since``
diff parser, the Python line mutator, the equivalents list, cargo-mutants' outcomes and the
report. Nothing here runs mutmut, cargo-mutants or a mutant's tests."""

from __future__ import annotations

import datetime as dt
import importlib.util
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

    report = mutants.render(
        results, "tools/mutants.sh --module echo", dt.datetime(2026, 1, 1, tzinfo=dt.timezone.utc),
        90.0, ["echo"], ["echo", "grid"], None, "",
    )  # fmt: skip
    assert "**partial run**" in report and "not run: grid" in report
    row = "| echo | rust | `rust/src/echo/cluster.rs` | 4 | 1 | 1 | 1 | 0 | 1 | 50.0 % |"
    assert row in report
    assert "`rust/src/echo/cluster.rs:19` replace > with >=" in report
    assert "`rust/src/echo/cluster.rs:20` replace += with *= (timeout)" in report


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
