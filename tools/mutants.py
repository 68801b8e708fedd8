"""The mutation job (issue 27): mutate the code, run the tests that exercise it, report.

Python files are mutated by a small line mutator of this file (see ``python_mutants``):
one mutant at a time is written over the real file, the module's tests run with a
timeout, and the file is restored (try/finally, and the job checks at the end that the
files it mutated are byte for byte what they were). Rust files go to ``cargo mutants``,
whose ``outcomes.json`` is read into the same table. The map of modules, files and tests is
``tools/mutation_scope.toml``; reviewed equivalent mutants are in
``tools/mutation_equivalents.toml``. The report is written to ``docs/mutation.md`` (or
``--out``) by the job itself.

Run it through ``tools/mutants.sh``; ``docs/testing.md`` tells how.
"""

from __future__ import annotations

import argparse
import ast
import concurrent.futures
import dataclasses
import datetime as dt
import fcntl
import hashlib
import io
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tokenize
from collections.abc import Iterable
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parent.parent
SCOPE = ROOT / "tools" / "mutation_scope.toml"
EQUIVALENTS = ROOT / "tools" / "mutation_equivalents.toml"

KILLED, SURVIVED, TIMEOUT, EQUIVALENT, UNVIABLE, NOT_RUN = (
    "killed",
    "survived",
    "timeout",
    "equivalent",
    "unviable",
    "not run",
)
OUTCOMES = (KILLED, SURVIVED, TIMEOUT, EQUIVALENT, UNVIABLE, NOT_RUN)

# --budget: a time.monotonic() after which no new mutant starts (CLOCK_MONOTONIC is one
# clock for every process of the machine, so the pytest workers read the same deadline).
DEADLINE: float | None = None
# --fresh: every Python mutant in a fresh pytest over all of its file's tests (slow; to check
# that the fork's test selection decides as the old way does).
FRESH = False

# Token-level operators: (token type, text) -> replacement.
_OP_SWAPS = {
    "<": "<=",
    "<=": "<",
    ">": ">=",
    ">=": ">",
    "==": "!=",
    "!=": "==",
    "+": "-",
    "-": "+",
}
_NAME_SWAPS = {
    "and": "or",
    "or": "and",
    "max": "min",
    "min": "max",
    "True": "False",
    "False": "True",
}
NO_MUTATE = "pragma: no mutate"


@dataclasses.dataclass(frozen=True)
class Mutant:
    """One mutation of one file: ``text`` is the whole mutated file (Python)."""

    file: str  # from the repository root
    line: int  # 1-based
    source_line: str  # the original line, stripped
    mutation: str  # e.g. "`<` -> `<=`"
    text: str = ""
    occurrence: int = 1  # the same mutation's place on its line, from the left

    @property
    def label(self) -> str:
        """The mutation, with its place on the line when it is not the first there."""
        return self.mutation if self.occurrence == 1 else f"{self.mutation} (#{self.occurrence})"


@dataclasses.dataclass
class Result:
    module: str
    tool: str  # "python" or "rust"
    mutant: Mutant
    outcome: str
    seconds: float = 0.0


# --------------------------------------------------------------------------- diffs


_HUNK = re.compile(r"^@@ -\d+(?:,\d+)? \+(\d+)(?:,(\d+))? @@")


def changed_lines(diff_text: str) -> dict[str, set[int]]:
    """Map each file of a ``git diff -U0`` to the lines (of the new file) it added or changed.

    A hunk ``@@ -a,b +c,d @@`` touches the new lines c .. c+d-1 (d defaults to 1; d = 0 is a
    pure deletion, which touches no line of the new file). A deleted file has no lines.
    """
    out: dict[str, set[int]] = {}
    current: str | None = None
    for raw in diff_text.splitlines():
        if raw.startswith("+++ "):
            name = raw[4:].strip()
            if name == "/dev/null":
                current = None
            else:
                current = name[2:] if name.startswith("b/") else name
                out.setdefault(current, set())
            continue
        m = _HUNK.match(raw)
        if m and current is not None:
            start = int(m.group(1))
            count = 1 if m.group(2) is None else int(m.group(2))
            out[current].update(range(start, start + count))
    return out


def git_diff(ref: str, files: Iterable[str], context: int = 0) -> str:
    files = list(files)
    if not files:
        return ""
    cmd = ["git", "diff", f"-U{context}", ref, "--", *files]
    return subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, text=True).stdout


# --------------------------------------------------------------------------- equivalents


def load_equivalents(path: Path = EQUIVALENTS) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with path.open("rb") as f:
        data = tomllib.load(f)
    entries = data.get("equivalent", [])
    for e in entries:
        for key in ("file", "line", "mutation", "reason"):
            if not str(e.get(key, "")).strip():
                raise SystemExit(f"{path}: an [[equivalent]] entry has no {key!r}: {e}")
    return entries


def is_equivalent(m: Mutant, equivalents: list[dict[str, str]]) -> bool:
    """Whether a reviewed entry names ``m``: its file, line text and mutation, and its
    ``occurrence`` when the entry gives one (else every occurrence on the line)."""
    return any(
        e["file"] == m.file and e["line"].strip() == m.source_line and e["mutation"] == m.mutation
        and int(e.get("occurrence", m.occurrence)) == m.occurrence
        for e in equivalents
    )  # fmt: skip


def _number_occurrences(mutants: list[Mutant], cols: list[int]) -> list[Mutant]:
    """The mutants with their ``occurrence`` set: each one's rank, by column, among the
    mutants of the same file, line and mutation."""
    out = list(mutants)
    groups: dict[tuple[str, int, str], list[int]] = {}
    for i, m in enumerate(mutants):
        groups.setdefault((m.file, m.line, m.mutation), []).append(i)
    for members in groups.values():
        for rank, i in enumerate(sorted(members, key=lambda i: cols[i]), start=1):
            out[i] = dataclasses.replace(mutants[i], occurrence=rank)
    return out


# --------------------------------------------------------------------------- Python mutants


def _line_offsets(text: str) -> list[int]:
    offsets = [0]
    for line in text.splitlines(keepends=True):
        offsets.append(offsets[-1] + len(line))
    return offsets


def _bump(number: str) -> str | None:
    """``number`` + 1 as a literal, or None for literals left alone (complex, huge)."""
    try:
        value = ast.literal_eval(number)
    except (ValueError, SyntaxError):
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    if isinstance(value, float) and (value != value or abs(value) > 1e300):
        return None
    return repr(value + 1)


def _skipped_lines(tree: ast.AST, lines: list[str]) -> set[int]:
    """Lines never mutated: docstrings, ``__all__``, ``if TYPE_CHECKING:`` blocks, the
    ``pragma: no mutate`` lines, and annotations (they do nothing at run time)."""
    skip: set[int] = set()
    for i, line in enumerate(lines, start=1):
        if NO_MUTATE in line:
            skip.add(i)
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            test = node.test
            name = getattr(test, "id", None) or getattr(test, "attr", None)
            if name == "TYPE_CHECKING":
                skip.update(range(node.lineno, (node.end_lineno or node.lineno) + 1))
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(getattr(t, "id", None) == "__all__" for t in targets):
                skip.update(range(node.lineno, (node.end_lineno or node.lineno) + 1))
    return skip


def _annotation_spans(tree: ast.AST) -> list[tuple[int, int, int, int]]:
    spans = []
    for node in ast.walk(tree):
        ann = []
        if isinstance(node, ast.arg) and node.annotation is not None:
            ann.append(node.annotation)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.returns:
            ann.append(node.returns)
        if isinstance(node, ast.AnnAssign):
            ann.append(node.annotation)
        for a in ann:
            spans.append((a.lineno, a.col_offset, a.end_lineno or a.lineno, a.end_col_offset or 0))
    return spans


def _inside(pos: tuple[int, int], spans: list[tuple[int, int, int, int]]) -> bool:
    return any((l0, c0) <= pos < (l1, c1) for l0, c0, l1, c1 in spans)


def python_mutants(path: Path, only_lines: set[int] | None = None) -> list[Mutant]:
    """The mutants of one Python file, in order of position.

    Operators: comparison flips (``<``/``<=``, ``>``/``>=``, ``==``/``!=``), ``+``/``-``,
    ``and``/``or``, ``max``/``min``, ``True``/``False``, a number constant + 1, and dropping
    a ``+ c`` / ``- c`` term whose ``c`` is a number. Strings, comments, docstrings and
    annotations are not mutated; a mutant that does not compile is dropped.
    """
    try:
        rel = str(path.resolve().relative_to(ROOT))
    except ValueError:  # a file outside the repository (the tool's own tests)
        rel = str(path)
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines()
    offsets = _line_offsets(text)
    tree = ast.parse(text)
    skip = _skipped_lines(tree, lines)
    annotations = _annotation_spans(tree)

    edits: list[tuple[int, int, int, str, str]] = []  # line, start, end, new, label

    def want(line: int) -> bool:
        return line not in skip and (only_lines is None or line in only_lines)

    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        (line, col), (eline, ecol) = tok.start, tok.end
        if not want(line) or _inside(tok.start, annotations):
            continue
        start, end = offsets[line - 1] + col, offsets[eline - 1] + ecol
        new = None
        if tok.type == tokenize.OP and tok.string in _OP_SWAPS:
            new = _OP_SWAPS[tok.string]
        elif tok.type == tokenize.NAME and tok.string in _NAME_SWAPS:
            new = _NAME_SWAPS[tok.string]
        elif tok.type == tokenize.NUMBER:
            new = _bump(tok.string)
        if new is not None:
            edits.append((line, start, end, new, f"`{tok.string}` -> `{new}`"))

    for node in ast.walk(tree):
        if (
            isinstance(node, ast.BinOp)
            and isinstance(node.op, ast.Add | ast.Sub)
            and isinstance(node.right, ast.Constant)
            and isinstance(node.right.value, int | float)
            and not isinstance(node.right.value, bool)
            and want(node.lineno)
        ):
            seg = ast.get_source_segment(text, node)
            left = ast.get_source_segment(text, node.left)
            if seg is None or left is None:
                continue
            start = offsets[node.lineno - 1] + node.col_offset
            end = offsets[(node.end_lineno or node.lineno) - 1] + (node.end_col_offset or 0)
            sign = "+" if isinstance(node.op, ast.Add) else "-"
            term = f"{sign} {ast.get_source_segment(text, node.right)}"
            edits.append((node.lineno, start, end, left, f"drop `{term}`"))

    mutants = []
    cols: list[int] = []
    seen = set()
    for line, start, end, new, label in sorted(edits, key=lambda e: (e[1], e[4])):
        mutated = text[:start] + new + text[end:]
        if mutated in seen:
            continue
        seen.add(mutated)
        try:
            compile(mutated, rel, "exec")
        except SyntaxError:
            continue
        mutants.append(Mutant(rel, line, lines[line - 1].strip(), label, mutated))
        cols.append(start)
    return _number_occurrences(mutants, cols)


def _journal_dir() -> Path:
    key = hashlib.sha256(str(ROOT).encode()).hexdigest()[:12]
    d = Path(tempfile.gettempdir()) / f"nimscore-mutants-journal-{key}"
    d.mkdir(exist_ok=True)
    return d


def _journal(rel: str) -> Path:
    """Where the original of a file under mutation is kept until it is restored."""
    return _journal_dir() / rel.replace("/", "__")


def take_lock() -> object:
    """One mutating run at a time per tree: the lock is held until the process ends."""
    lock = open(_journal_dir().with_suffix(".lock"), "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise SystemExit("another tools/mutants.sh run is mutating this tree") from None
    return lock


def restore_from_journal() -> list[str]:
    """Put back the files an earlier run left mutated (it was killed: SIGKILL, power)."""
    restored = []
    for saved in sorted(_journal_dir().iterdir()):
        rel = saved.name.replace("__", "/")
        target = ROOT / rel
        if target.exists() and target.read_bytes() != saved.read_bytes():
            target.write_bytes(saved.read_bytes())
            restored.append(rel)
        saved.unlink()
    return restored


def _pytest_cmd(tests: list[str], source: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "pytest",
        "-x",
        "-q",
        "--no-header",
        "-p",
        "no:cacheprovider",
        *tests,
        "--doctest-modules",
        source,
    ]


def _test_env(pycache: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT / "python") + os.pathsep + env.get("PYTHONPATH", "")
    # Never read or write a .pyc: a mutant of the same size written within the same
    # second as the original would otherwise be served the original's bytecode.
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env["PYTHONPYCACHEPREFIX"] = pycache
    return env


def _fork_cmd(tests: list[str], sources: list[str]) -> list[str]:
    """pytest with the fork plugin (tools/mutants_fork.py): collect once, fork per mutant."""
    return [
        sys.executable, "-m", "pytest", "-q", "--no-header", "-p", "no:cacheprovider",
        "-p", "mutants_fork", *tests, "--doctest-modules", *sources,
    ]  # fmt: skip


def run_python_group(
    module: str,
    files: list[tuple[str, list[Mutant]]],
    tests: list[str],
    timeout_factor: float,
    equivalents: list[dict[str, str]],
    env: dict[str, str],
) -> list[Result]:
    """The mutants of files that share a test list, through one pytest process with the
    fork plugin: one collection and one unmutated baseline for all of them.

    The plugin rewrites a file for each of its mutants and puts it back; the journal keeps
    the originals in case this process is killed, and each file is checked byte for byte
    after.
    """
    results: list[Result] = []
    todo: list[tuple[str, list[Mutant]]] = []
    for rel, mutants in files:
        mine = []
        for m in mutants:
            if is_equivalent(m, equivalents):
                results.append(Result(module, "python", m, EQUIVALENT))
            else:
                mine.append(m)
        if mine:
            todo.append((rel, mine))
    if not todo:
        return results
    if DEADLINE is not None and time.monotonic() > DEADLINE:
        return results + [Result(module, "python", m, NOT_RUN) for _, ms in todo for m in ms]
    originals = {rel: (ROOT / rel).read_bytes() for rel, _ in todo}
    for rel, data in originals.items():
        _journal(rel).write_bytes(data)
    work = Path(tempfile.mkdtemp(prefix="nimscore-mutants-"))
    job = {
        "root": str(ROOT),
        "results": str(work / "results.jsonl"),
        "workdir": str(work),
        "timeout_factor": timeout_factor,
        "deadline": DEADLINE,
        "fresh": FRESH,
        "sources": [
            {
                "source": str(ROOT / rel),
                "fresh_cmd": _pytest_cmd(tests, rel),
                "fresh_base": _pytest_cmd([], rel)[:-2],  # without tests and doctests
                "mutants": [{"line": m.line, "text": m.text} for m in ms],
            }
            for rel, ms in todo
        ],
    }
    (work / "job.json").write_text(json.dumps(job), encoding="utf-8")
    wenv = dict(env)
    wenv["NIMSCORE_MUTANTS_JOB"] = str(work / "job.json")
    wenv["PYTHONPATH"] = str(ROOT / "tools") + os.pathsep + wenv.get("PYTHONPATH", "")
    cmd = _fork_cmd(tests, [rel for rel, _ in todo])
    total = sum(len(ms) for _, ms in todo)
    names = ", ".join(rel for rel, _ in todo)
    done = 0
    t0 = time.monotonic()
    proc: subprocess.Popen | None = None
    try:
        with (work / "worker.log").open("wb") as out:
            proc = subprocess.Popen(
                cmd, cwd=ROOT, env=wenv, stdin=subprocess.DEVNULL, stdout=out,
                stderr=subprocess.STDOUT, start_new_session=True,
            )  # fmt: skip
            _CHILDREN.append(proc)
            while True:
                finished = proc.poll() is not None
                records = _read_records(work / "results.jsonl")
                for r in records[done:]:
                    done += 1
                    if "error" in r:
                        log = (
                            r.get("log")
                            or (work / "worker.log").read_text(encoding="utf-8", errors="replace")[
                                -3000:
                            ]
                        )
                        raise SystemExit(f"{log}\n{names}: {r['error']}: {shlex.join(cmd)}")
                    if "baseline" in r:
                        say(
                            f"[{module}] {names}: baseline {r['baseline']:.1f} s over "
                            f"{r['tests']} tests ({r['spawning']} start a process)"
                        )
                        continue
                    rel, ms = todo[r["file"]]
                    m = ms[r["index"]]
                    results.append(Result(module, "python", m, r["outcome"], r["seconds"]))
                    say(
                        f"  {r['index'] + 1}/{len(ms)} {rel}:{m.line} {m.label}: "
                        f"{r['outcome']} ({r['seconds']:.1f} s, {r['mode']}, "
                        f"{r['tests'] if r['tests'] >= 0 else 'all'} tests)"
                    )
                if finished:
                    break
                time.sleep(0.2)
        got = done - 1  # the first record is the baseline's
        if proc.returncode != 0 or got < total:
            tail = (work / "worker.log").read_text(encoding="utf-8", errors="replace")[-3000:]
            raise SystemExit(
                f"{tail}\n{names}: the mutation worker stopped (exit {proc.returncode}) "
                f"after {got} of {total} mutants: {shlex.join(cmd)}"
            )
    finally:
        if proc is not None and proc.poll() is None:  # stopped: the worker kills its fork
            proc.terminate()
            proc.wait(timeout=60)
        for rel, data in originals.items():
            path = ROOT / rel
            if path.read_bytes() != data:
                path.write_bytes(data)
            _journal(rel).unlink(missing_ok=True)
        shutil.rmtree(work, ignore_errors=True)
    say(f"[{module}] {names}: {total} mutants in {time.monotonic() - t0:.0f} s")
    return results


def _read_records(path: Path) -> list[dict]:
    if not path.exists():
        return []
    lines = path.read_text(encoding="utf-8").splitlines()
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # a line being written
            break
    return out


def run_python(
    work: list[tuple[str, str, list[str]]],
    only: dict[str, set[int]] | None,
    timeout_factor: float,
    equivalents: list[dict[str, str]],
    jobs: int = 1,
) -> list[Result]:
    """Every (module, file, tests) of ``work``, ``jobs`` files at a time (one pytest each)."""
    pycache = tempfile.mkdtemp(prefix="nimscore-mutants-pyc-")
    env = _test_env(pycache)
    todo: list[tuple[str, str, list[str], list[Mutant]]] = []
    for module, rel, tests in work:
        wanted = None if only is None else only.get(rel, set())
        if wanted is not None and not wanted:
            continue
        mutants = python_mutants(ROOT / rel, wanted)
        say(f"[{module}] {rel}: {len(mutants)} mutants")
        if mutants:
            todo.append((module, rel, tests, mutants))
    # Files with the same tests share one worker (one collection, one baseline).
    groups: dict[tuple[str, tuple[str, ...]], list[tuple[str, list[Mutant]]]] = {}
    for module, rel, tests, mutants in todo:
        groups.setdefault((module, tuple(tests)), []).append((rel, mutants))
    # The biggest groups first, so that the last one to finish is a small one; under a
    # --budget the smallest first, so that as many as can be are run to the end.
    order = sorted(
        groups.items(),
        key=lambda g: (1 if DEADLINE is not None else -1) * sum(len(ms) for _, ms in g[1]),
    )
    results: list[Result] = []
    # Not a `with` block: its exit would wait for the running files before a SIGTERM's
    # SystemExit could stop their workers.
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=max(1, jobs))
    try:
        futures = [
            pool.submit(
                run_python_group, module, files, list(tests), timeout_factor, equivalents, env
            )
            for (module, tests), files in order
        ]
        for f in futures:
            results += f.result()
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        _stop_children()
        raise
    finally:
        pool.shutdown(wait=True)
        shutil.rmtree(pycache, ignore_errors=True)
    return results


# --------------------------------------------------------------------------- Rust mutants


_RUST_OUTCOME = {
    "CaughtMutant": KILLED,
    "MissedMutant": SURVIVED,
    "Timeout": TIMEOUT,
    "Unviable": UNVIABLE,
}


def parse_cargo_mutants(
    outcomes: dict,
    module: str,
    equivalents: list[dict[str, str]],
    only_files: set[str] | None = None,
) -> list[Result]:
    """Read cargo-mutants' ``outcomes.json`` into results (the baseline is left out)."""
    found: list[tuple[Mutant, str, float]] = []
    cols: list[int] = []
    for o in outcomes.get("outcomes", []):
        scenario = o.get("scenario")
        if not isinstance(scenario, dict) or "Mutant" not in scenario:
            continue
        mut = scenario["Mutant"]
        file = mut.get("file", "?")
        if only_files is not None and file not in only_files:
            continue
        start = (mut.get("span") or {}).get("start") or {}
        line = int(start.get("line", 0))
        name = mut.get("name") or _describe_rust(mut)
        # cargo-mutants' name starts with "file:line:col: "; the table keeps the mutation.
        mutation = re.sub(r"^\S+:\d+:\d+:\s*", "", name)
        source_line = ""
        path = ROOT / file
        if line and path.exists():
            src = path.read_text(encoding="utf-8").splitlines()
            if line <= len(src):
                source_line = src[line - 1].strip()
        outcome = _RUST_OUTCOME.get(o.get("summary", ""), o.get("summary", "?"))
        secs = sum(float(p.get("duration", 0) or 0) for p in o.get("phase_results", []))
        found.append((Mutant(file, line, source_line, mutation), outcome, secs))
        cols.append(int(start.get("column", 0)))
    numbered = _number_occurrences([m for m, _, _ in found], cols)
    results = []
    for m, (_, outcome, secs) in zip(numbered, found, strict=True):
        if outcome == SURVIVED and is_equivalent(m, equivalents):
            outcome = EQUIVALENT
        results.append(Result(module, "rust", m, outcome, secs))
    return results


def _describe_rust(mut: dict) -> str:
    fn = (mut.get("function") or {}).get("function_name", "?")
    genre = mut.get("genre", "")
    return f"{genre} {mut.get('replacement', '?')} in {fn}".strip()


def run_rust(
    module: str,
    files: list[str],
    test_args: list[str],
    since: str | None,
    timeout_factor: float,
    equivalents: list[dict[str, str]],
    in_place: bool = False,
    cargo_test_args: list[str] | None = None,
    jobs: int = 1,
    keep: Path | None = None,
) -> list[Result]:
    if not files:
        return []
    if (
        shutil.which("cargo-mutants") is None
        and not (Path.home() / ".cargo" / "bin" / "cargo-mutants").exists()
    ):
        raise SystemExit("cargo-mutants is not installed: cargo install --locked cargo-mutants")
    out_dir = Path(tempfile.mkdtemp(prefix="nimscore-cargo-mutants-"))
    try:
        cmd = ["cargo", "mutants", "-j", str(jobs), "--no-shuffle", "--timeout-multiplier",
               str(timeout_factor), "-o", str(out_dir)]  # fmt: skip
        # e.g. --lib: build and run only the crate's own tests. --cargo-arg, not
        # --cargo-test-arg: the latter reaches only the test phase, and each mutant's build
        # would still compile the cdylib, the examples and tests/*.rs.
        for a in cargo_test_args or []:
            cmd += [f"--cargo-arg={a}"]
        for f in files:
            cmd += ["--file", f]
        if since is not None:
            diff = git_diff(since, files, context=3)
            if not diff.strip():
                say(f"[{module}] no Rust line changed since {since}")
                return []
            diff_file = out_dir / "since.diff"
            diff_file.write_text(diff, encoding="utf-8")
            cmd += ["--in-diff", str(diff_file)]
        if in_place:  # CI's clean clone: build in the tree's own target/, already built
            cmd += ["--in-place"]
        if test_args:
            cmd += ["--", *test_args]
        listed = subprocess.run(
            [*cmd[:2], "--list", *[a for a in cmd[2:] if a not in ("--no-shuffle",)]],
            cwd=ROOT, capture_output=True, text=True,
        )  # fmt: skip
        planned = [ln for ln in listed.stdout.splitlines() if ln.strip()]
        say(f"[{module}] {shlex.join(cmd)}: {len(planned)} mutants")
        if not planned:
            return []
        env = dict(os.environ)
        if not in_place:
            # A copy builds its own target/: without debug info each mutant links ~10% faster.
            # (In place, the tree's target/ is built with it: changing it would rebuild all.)
            env.setdefault("CARGO_PROFILE_DEV_DEBUG", "0")
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env)
        _CHILDREN.append(proc)
        stopped = False
        try:
            while proc.poll() is None:
                if DEADLINE is not None and time.monotonic() > DEADLINE:
                    say(f"[{module}] --budget spent: stopping cargo mutants")
                    stopped = True
                    proc.terminate()
                    proc.wait(timeout=120)
                    break
                time.sleep(0.5)
        finally:
            if proc.poll() is None:  # the job was stopped: stop cargo mutants too
                proc.terminate()
                proc.wait(timeout=60)
        # 0: all caught; 2: some missed; 3: some timed out. Others: the run itself failed.
        if not stopped and proc.returncode not in (0, 2, 3):
            raise SystemExit(f"cargo mutants failed (exit {proc.returncode})")
        outcomes_path = out_dir / "mutants.out" / "outcomes.json"
        if keep is not None and outcomes_path.exists():
            keep.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(outcomes_path, keep / f"{module}.json")
        outcomes = (
            json.loads(outcomes_path.read_text(encoding="utf-8")) if outcomes_path.exists() else {}
        )
        results = parse_cargo_mutants(outcomes, module, equivalents)
        unreached = Mutant(files[0], 0, "", "(not reached)")
        for _ in range(max(0, len(planned) - len(results))):
            results.append(Result(module, "rust", unreached, NOT_RUN))
        return results
    finally:
        shutil.rmtree(out_dir, ignore_errors=True)


# --------------------------------------------------------------------------- report


#: Options whose value is a path: one outside the tree is shown by its name alone.
_PATH_OPTIONS = ("--out", "--rust-outcomes", "--keep-rust-outcomes", "--combine")


def _in_tree(path: str) -> bool:
    """Whether ``path`` (relative paths are the tree's own) lies inside the repository."""
    return (ROOT / path).resolve().is_relative_to(ROOT.resolve())


def _counts(results: list[Result]) -> dict[str, int]:
    c = dict.fromkeys(OUTCOMES, 0)
    for r in results:
        c[r.outcome] = c.get(r.outcome, 0) + 1
    return c


def _score(c: dict[str, int]) -> str:
    denom = c[KILLED] + c[SURVIVED]
    return "n/a" if denom == 0 else f"{100.0 * c[KILLED] / denom:.1f} %"


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def git_commit() -> str:
    """The commit the tree is at, with ``+changes`` when tracked files differ from it."""

    def git(*a: str) -> str:
        out = subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True)
        return out.stdout.strip() if out.returncode == 0 else ""

    head = git("rev-parse", "--short=12", "HEAD") or "unknown"
    return head + (" +changes" if git("status", "--porcelain", "--untracked-files=no") else "")


def sections_of(results: list[Result], halves: list[tuple[str, str]], run: dict) -> dict:
    """What the report shows of each (module, tool) half of a run, keyed ``module/tool``:
    the run that made it (command, commit, date, run time, notes), the counts per file,
    the survivors and timeouts, and the equivalents. The job saves these beside the report
    (``<out>.json``) so that ``--merge`` can put a module run later into the same table."""
    out: dict[str, dict] = {}
    for module, tool in halves:
        rs = [r for r in results if r.module == module and r.tool == tool]
        files: dict[str, list[Result]] = {}
        for r in rs:
            files.setdefault(r.mutant.file, []).append(r)
        out[f"{module}/{tool}"] = {
            "module": module,
            "tool": tool,
            "run": run,
            "files": {f: _counts(v) for f, v in sorted(files.items())},
            "survivors": [
                {
                    "file": r.mutant.file,
                    "line": r.mutant.line,
                    "label": r.mutant.label,
                    "outcome": r.outcome,
                    "source_line": r.mutant.source_line,
                }
                for r in sorted(rs, key=lambda r: (r.mutant.file, r.mutant.line))
                if r.outcome in (SURVIVED, TIMEOUT)
            ],
            "equivalents": [
                {"file": r.mutant.file, "line": r.mutant.line, "label": r.mutant.label}
                for r in rs
                if r.outcome == EQUIVALENT
            ],
        }
    return out


def _sum(counts: Iterable[dict[str, int]]) -> dict[str, int]:
    total = dict.fromkeys(OUTCOMES, 0)
    for c in counts:
        for k in OUTCOMES:
            total[k] += c.get(k, 0)
    return total


def render(sections: dict[str, dict], halves: Iterable[tuple[str, str]]) -> str:
    """The report: ``sections`` (from :func:`sections_of`, of one run or merged from
    several) against ``halves``, every (module, tool) half the map has."""
    out = ["# Mutation testing: the last run", ""]
    out.append(
        "Written by `tools/mutants.sh` (do not edit by hand: rerun it). How to run it and "
        "how to mark a mutant equivalent: [testing.md](testing.md#mutation-job)."
    )
    out.append("")
    runs: list[dict] = []
    for sec in sections.values():
        if sec["run"] not in runs:
            runs.append(sec["run"])
    runs.sort(key=lambda r: r["date"])
    halves = list(halves)
    missing = [f"{m} ({t})" for m, t in halves if f"{m}/{t}" not in sections]
    narrowed = [r for r in runs if r.get("narrowed")]
    not_run = sum(c[NOT_RUN] for sec in sections.values() for c in sec["files"].values())
    if len(runs) == 1:
        run = runs[0]
        out.append(f"* command: `{run['command']}`")
        out.append(f"* commit: {run['commit']}")
        out.append(f"* date: {run['date']}")
        out.append(f"* run time: {run['seconds'] / 60:.1f} min ({run['seconds']:.0f} s)")
        if run.get("notes"):
            out.append(f"* notes: {run['notes']}")
    elif runs:
        out.append(
            f"* {len(runs)} runs, merged (`--merge`, `--combine`; each module half from its "
            "last run):"
        )
        out.append("")
        out.append("| run | command | commit | date | run time | module halves | notes |")
        out.append("|---:|---|---|---|---:|---|---|")
        for i, run in enumerate(runs, 1):
            mine = [f"{s['module']} ({s['tool']})" for s in sections.values() if s["run"] == run]
            out.append(
                f"| {i} | `{run['command']}` | {run['commit']} | {run['date']} | "
                f"{run['seconds'] / 60:.1f} min | {', '.join(mine)} | {run.get('notes', '')} |"
            )
        out.append("")
        total = sum(r["seconds"] for r in runs)
        out.append(f"* run time, all runs: {total / 60:.1f} min ({total:.0f} s)")
    if missing or narrowed or not_run:
        why = []
        if missing:
            why.append("not run: " + ", ".join(missing))
        if narrowed:
            why.append(
                "narrowed to some lines or files ("
                + ", ".join(r["narrowed"] for r in narrowed)
                + ")"
            )
        if not_run:
            why.append(f"{not_run} mutants not run (--budget)")
        out.append("* **partial**: " + "; ".join(why))
    else:
        out.append("* full: every module of `tools/mutation_scope.toml`, Python and Rust")
    out.append("")
    out.append("score = killed / (killed + survived); a timeout counts as neither.")
    out.append("")
    out.append(
        "| module | tool | file | mutants | killed | survived | timeout | equivalent "
        "| unviable | not run | score |"
    )
    out.append("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    modules = list(dict.fromkeys(m for m, _ in halves))
    mine = {m: [sections[f"{m}/{t}"] for mm, t in halves if mm == m and f"{m}/{t}" in sections]
            for m in modules}  # fmt: skip
    for module in modules:
        if not mine[module]:
            continue
        for sec in mine[module]:
            for file, c in sec["files"].items():
                n = sum(c.values())
                out.append(
                    f"| {module} | {sec['tool']} | `{file}` | {n} | {c[KILLED]} | "
                    f"{c[SURVIVED]} | {c[TIMEOUT]} | {c[EQUIVALENT]} | {c[UNVIABLE]} | "
                    f"{c[NOT_RUN]} | {_score(c)} |"
                )
        c = _sum(c for sec in mine[module] for c in sec["files"].values())
        out.append(
            f"| **{module}** | | **all** | **{sum(c.values())}** | **{c[KILLED]}** | "
            f"**{c[SURVIVED]}** | **{c[TIMEOUT]}** | **{c[EQUIVALENT]}** | "
            f"**{c[UNVIABLE]}** | **{c[NOT_RUN]}** | **{_score(c)}** |"
        )
    out.append("")
    out.append("## Survivors")
    out.append("")
    out.append(
        "Each is a change no test noticed: write the test that fails on it, or, when the "
        "change does not change what the code does, add it to "
        "`tools/mutation_equivalents.toml` with the reason."
    )
    for module in modules:
        if not mine[module]:
            continue
        surv = sorted(
            (s for sec in mine[module] for s in sec["survivors"]),
            key=lambda s: (s["file"], s["line"]),
        )
        out.append("")
        out.append(f"### {module}")
        out.append("")
        if not surv:
            out.append("None.")
            continue
        for s in surv:
            tag = "" if s["outcome"] == SURVIVED else " (timeout)"
            line = s["source_line"].replace("`", "'")
            out.append(f"* `{s['file']}:{s['line']}` {s['label']}{tag}: `{line}`")
    eq = [e for m in modules for sec in mine[m] for e in sec["equivalents"]]
    if eq:
        out.append("")
        out.append("## Equivalent (reviewed, `tools/mutation_equivalents.toml`)")
        out.append("")
        for e in eq:
            out.append(f"* `{e['file']}:{e['line']}` {e['label']}")
    out.append("")
    return "\n".join(out)


def halves_of(scope: dict[str, dict]) -> dict[tuple[str, str], list[str]]:
    """Every (module, tool) half of the map, with its files."""
    return {
        (m, tool): cfg[tool] for m, cfg in scope.items() for tool in ("python", "rust")
        if cfg.get(tool)
    }  # fmt: skip


def merged(
    old_path: Path,
    new: dict[str, dict],
    halves: dict[tuple[str, str], list[str]],
    *,
    prefer_new: bool = True,
) -> dict:
    """``new`` over the sections saved at ``old_path`` (a module half run now replaces the
    saved one; the rest stay, each with its own run). A saved half the map no longer has,
    or whose files are no longer the map's, is dropped (reported as not run).
    ``prefer_new=False`` (``--combine``): the saved file's halves win over ``new``."""
    try:
        old = json.loads(old_path.read_text(encoding="utf-8"))["sections"]
    except FileNotFoundError:
        return dict(new)
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise SystemExit(f"--merge: {old_path} is not a report's sections file ({exc})") from exc
    files = {f"{m}/{t}": sorted(fs) for (m, t), fs in halves.items()}
    out = {k: v for k, v in old.items() if k in files and sorted(v["files"]) == files[k]}
    if prefer_new:  # the run made now replaces the saved one
        out.update(new)
    else:  # --combine: the file read now (old_path) replaces what earlier files gave
        out = {**new, **out}
    return {k: out[k] for k in (f"{m}/{t}" for m, t in halves) if k in out}


# --------------------------------------------------------------------------- main


_CHILDREN: list[subprocess.Popen] = []


def _stop_children() -> None:
    for child in _CHILDREN:
        if child.poll() is None:
            child.terminate()


def _terminate(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def say(msg: str) -> None:
    print(msg, flush=True)  # noqa: T201


def load_scope(path: Path = SCOPE) -> dict[str, dict]:
    with path.open("rb") as f:
        return tomllib.load(f)["modules"]


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="tools/mutants.sh", description=__doc__.split("\n")[0])
    p.add_argument("--module", action="append", default=[], help="a module of the map (repeatable)")
    p.add_argument("--file", action="append", default=[], help="only this file of the modules")
    p.add_argument("--since", metavar="REF", help="only mutants on lines changed since REF")
    lang = p.add_mutually_exclusive_group()
    lang.add_argument("--python-only", action="store_true")
    lang.add_argument("--rust-only", action="store_true")
    p.add_argument(
        "--python-jobs", type=int, default=None, metavar="N",
        help="Python files run side by side (default: 1 beside the Rust half, 2 without it)",
    )  # fmt: skip
    p.add_argument(
        "--rust-jobs", type=int, default=1, metavar="N",
        help="cargo mutants -j N: Rust mutants built and tested side by side (default 1)",
    )  # fmt: skip
    p.add_argument("--timeout-factor", type=float, default=3.0, help="timeout = factor x baseline")
    p.add_argument("--out", default="docs/mutation.md", help="the report (Markdown)")
    p.add_argument("--serial", action="store_true", help="run the Rust half after the Python one")
    p.add_argument(
        "--rust-outcomes", metavar="JSON", action="append", default=[],
        help="read the Rust results from this cargo-mutants outcomes.json instead of running "
        "it (repeatable: one per module, as --keep-rust-outcomes saves them)",
    )  # fmt: skip
    p.add_argument(
        "--keep-rust-outcomes", metavar="DIR",
        help="save each module's cargo-mutants outcomes.json as DIR/MODULE.json",
    )  # fmt: skip
    p.add_argument(
        "--budget", type=float, metavar="SECONDS",
        help="start no mutant after this long; the rest are reported as not run",
    )  # fmt: skip
    p.add_argument(
        "--fresh", action="store_true",
        help="no fork: a fresh pytest over all of a file's tests per mutant (to compare)",
    )  # fmt: skip
    p.add_argument(
        "--rust-in-place", action="store_true",
        help="cargo mutants --in-place: mutate and build in this tree (CI's clean clone)",
    )  # fmt: skip
    p.add_argument(
        "--merge", action="store_true",
        help="keep the modules of the last report (its .json beside it) that this run does "
        "not run, each with its own command, commit and run time",
    )  # fmt: skip
    p.add_argument(
        "--combine", metavar="JSON", action="append", default=[],
        help="run nothing: write the report from these reports' .json files (repeatable; "
        "a module half in a later file replaces one in an earlier)",
    )  # fmt: skip
    p.add_argument("--list", action="store_true", help="list the Python mutants, run nothing")
    p.add_argument(
        "--fail-on-survivor", action="store_true",
        help="exit 1 when a mutant survives (for CI's --since run)",
    )  # fmt: skip
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    scope = load_scope()
    all_modules = list(scope)
    modules = args.module or all_modules
    for m in modules:
        if m not in scope:
            raise SystemExit(f"unknown module {m!r}: one of {', '.join(all_modules)}")
    equivalents = load_equivalents()
    only_files = set(args.file)
    for f in only_files:
        if not any(f in scope[m].get("python", []) + scope[m].get("rust", []) for m in modules):
            raise SystemExit(f"--file {f}: not a file of the modules {', '.join(modules)}")

    def pick(files: list[str]) -> list[str]:
        return [f for f in files if not only_files or f in only_files]

    only: dict[str, set[int]] | None = None
    if args.since:
        py_files = [f for m in modules for f in scope[m].get("python", [])]
        only = changed_lines(git_diff(args.since, py_files))

    if args.combine:
        halves = halves_of(scope)
        sections: dict[str, dict] = {}
        for path in args.combine:
            if not Path(path).is_file():
                raise SystemExit(f"--combine: no such file {path}")
            sections = merged(Path(path), sections, halves, prefer_new=False)
        out = ROOT / args.out
        out.parent.mkdir(parents=True, exist_ok=True)
        _write_atomic(out.with_suffix(".json"), json.dumps({"sections": sections}, indent=1) + "\n")
        _write_atomic(out, render(sections, halves))
        say(f"report from {len(args.combine)} reports' sections: {args.out}")
        return 0

    if args.list:
        for m in modules:
            for rel in pick(scope[m].get("python", [])):
                wanted = None if only is None else only.get(rel, set())
                for mut in python_mutants(ROOT / rel, wanted):
                    say(f"{m}\t{rel}:{mut.line}\t{mut.label}\t{mut.source_line}")
        return 0

    if args.merge and (args.since or only_files):
        raise SystemExit("--merge takes whole modules: not with --since or --file")
    _lock = take_lock()  # held until the process ends
    commit = git_commit()  # before any file is mutated
    for rel in restore_from_journal():
        say(f"restored {rel}, which an earlier run left mutated")
    started = dt.datetime.now(dt.timezone.utc)
    t0 = time.monotonic()
    global DEADLINE, FRESH
    DEADLINE = None if args.budget is None else t0 + args.budget
    FRESH = args.fresh

    py_jobs = args.python_jobs or (2 if args.python_only or args.rust_outcomes else 1)

    def python_half() -> list[Result]:
        work = [
            (m, rel, scope[m].get("tests_by_file", {}).get(rel, scope[m].get("tests", [])))
            for m in (modules if not args.rust_only else [])
            for rel in pick(scope[m].get("python", []))
        ]
        return run_python(work, only, args.timeout_factor, equivalents, py_jobs)

    def rust_half() -> list[Result]:
        res: list[Result] = []
        for m in modules if not args.python_only else []:
            cfg = scope[m]
            res += run_rust(
                m, pick(cfg.get("rust", [])), cfg.get("rust_test_args", []), args.since,
                args.timeout_factor, equivalents, args.rust_in_place,
                cfg.get("rust_cargo_test_args", []), args.rust_jobs,
                Path(args.keep_rust_outcomes) if args.keep_rust_outcomes else None,
            )  # fmt: skip
        return res

    # The two halves run side by side, one process each (pytest; cargo mutants -j 1): the
    # 2 cores are used and neither half waits for the other. cargo mutants builds in a copy
    # of the tree, so the Python half's edits of the real files do not reach it.
    # The Python half runs in the main thread, where SIGTERM / SIGINT arrive as SystemExit /
    # KeyboardInterrupt, so that its finally restores the file under mutation.
    signal.signal(signal.SIGTERM, _terminate)
    # A job started in the background (nohup, &) inherits SIGINT ignored, and so would the
    # tests, where _thread.interrupt_main() then does nothing (tests/test_relay.py uses it).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        if args.rust_outcomes:
            results = python_half()
            for path in args.rust_outcomes:
                outcomes = json.loads(Path(path).read_text(encoding="utf-8"))
                for m in modules if not args.python_only else []:
                    files = set(pick(scope[m].get("rust", [])))
                    results += parse_cargo_mutants(outcomes, m, equivalents, only_files=files)
        elif args.serial:
            results = python_half() + rust_half()
        else:
            pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
            try:
                rust_future = pool.submit(rust_half)
                results = python_half()
                results += rust_future.result()
            except BaseException:
                _stop_children()
                raise
            finally:
                pool.shutdown(wait=True)
    except BaseException:
        # Stopped (SIGTERM, ^C) or failed: end the workers, whose own handlers put the file
        # under mutation back, so that the threads waiting on them can finish.
        _stop_children()
        raise
    seconds = time.monotonic() - t0

    notes = []
    if args.python_only:
        notes.append("Python only")
    if args.rust_only:
        notes.append("Rust only")
    for path in args.rust_outcomes:
        o = json.loads(Path(path).read_text(encoding="utf-8"))
        notes.append(
            f"Rust results read from an earlier `cargo mutants` run (cargo-mutants "
            f"{o.get('cargo_mutants_version', '?')}, {o.get('start_time', '?')[:19]} to "
            f"{(o.get('end_time') or 'not finished')[:19]} UTC), not included in the run time"
        )
    # The report names its command with paths as the repository sees them: a path outside
    # the tree (a scratch --out, a saved outcomes file) is the machine's: its name only.
    shown = list(argv if argv is not None else sys.argv[1:])
    for i, a in enumerate(shown):
        opt, eq, value = a.partition("=")
        if opt not in _PATH_OPTIONS:
            continue
        if eq and not _in_tree(value):
            shown[i] = f"{opt}={Path(value).name}"
        elif not eq and i + 1 < len(shown) and not _in_tree(shown[i + 1]):
            shown[i + 1] = Path(shown[i + 1]).name
    command = "tools/mutants.sh " + shlex.join(shown)
    narrowed = []
    if args.since:
        narrowed.append(f"only lines changed since `{args.since}`")
    if only_files:
        narrowed.append("only " + ", ".join(f"`{f}`" for f in sorted(only_files)))
    run = {
        "command": command.strip(),
        "commit": commit,
        "date": started.strftime("%Y-%m-%d %H:%M UTC"),
        "seconds": round(seconds, 1),
        "notes": "; ".join(notes),
        "narrowed": "; ".join(narrowed),
    }
    halves = halves_of(scope)
    ran = [
        (m, t) for (m, t) in halves
        if m in modules and not (t == "rust" and args.python_only)
        and not (t == "python" and args.rust_only)
    ]  # fmt: skip
    out = ROOT / args.out
    saved = out.with_suffix(".json")
    sections = sections_of(results, ran, run)
    if args.merge:
        sections = merged(saved, sections, halves)
    out.parent.mkdir(parents=True, exist_ok=True)
    _write_atomic(saved, json.dumps({"sections": sections}, indent=1) + "\n")
    _write_atomic(out, render(sections, halves))
    c = _counts(results)
    say(
        f"{len(results)} mutants: {c[KILLED]} killed, {c[SURVIVED]} survived, "
        f"{c[TIMEOUT]} timeout, {c[EQUIVALENT]} equivalent, {c[UNVIABLE]} unviable "
        f"in {seconds:.0f} s; report: {args.out}"
    )
    for r in results:
        if r.outcome == SURVIVED:
            m = r.mutant
            say(f"SURVIVED {m.file}:{m.line} {m.label}: {m.source_line}")
    if c[NOT_RUN]:
        say(f"warning: {c[NOT_RUN]} mutants not run: --budget spent")
    # A timeout is a mutant the tests did not let finish (a loop that no longer ends): the
    # table lists it, but only a survivor fails the run.
    if args.fail_on_survivor and c[SURVIVED]:
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
