"""pytest plugin of the mutation job (tools/mutants.py): collect once, run each mutant in a fork.

A fresh pytest per mutant pays the interpreter, numpy, nimscore and the collection of every
test file each time (2-4 s), and runs every test of the module until one fails. This plugin
does the expensive part once per source file:

1. pytest collects the module's tests as usual, in this process (the *parent*).
2. A forked child runs every collected test once, unmutated, with a line tracer on the file
   under mutation: which test (and which wider-scoped fixture) runs which line of it, how
   long each test takes, and which tests start a process. The tests' Python children
   trace the file too (tools/mutants_child.py, through a ``sitecustomize`` put on their
   ``PYTHONPATH``): their lines count as the test's (or the fixture's) that started them;
   a test with a child that hook cannot follow runs against every mutant.
   A test that fails unmutated stops the file: its mutants cannot be judged.
3. For each mutant, a forked child swaps the mutated functions' code objects into the
   already imported module (``function.__code__``; every reference to the function sees
   it) and runs, in collection order and stopping at the first failure, only the tests
   that ran the mutated statement plus the tests that start an untraced process. The
   mutated text is also on disk for those processes. A test that did not run the
   statement unmutated cannot see the mutation, so leaving it out changes no outcome.
4. A mutant the swap cannot express (a module-level statement, a class body, a default
   value, or a line that ran while the tests were being collected) runs the old way: a
   fresh pytest over all of the file's tests with the mutated file on disk.

The parent reads the job from the JSON file named by ``NIMSCORE_MUTANTS_JOB`` and appends
one JSON line per mutant to its ``results`` file. It never runs a test itself, so its
exit status is that of the collection.
"""

from __future__ import annotations

import ast
import dis
import gc
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import traceback
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mutants_child
import pytest

_JOB = os.environ.get("NIMSCORE_MUTANTS_JOB")


# --------------------------------------------------------------------------- code objects


# Every compile() here passes dont_inherit=True: without it the code would take this file's
# own `from __future__ import annotations`, and differ in its flags from the module's.


def _code_paths(code: types.CodeType, path: tuple = ()) -> dict[tuple, types.CodeType]:
    """Every code object under ``code`` keyed by its position: (name, how many code objects
    of that name come before it in the parent's consts). Not the const's index: a mutated
    number adds a const and would shift it."""
    out = {path: code}
    seen: dict[str, int] = {}
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            k = seen.get(const.co_name, 0)
            seen[const.co_name] = k + 1
            out.update(_code_paths(const, (*path, (const.co_name, k))))
    return out


def _own_shape(code: types.CodeType) -> tuple:
    """What a code object does itself, its nested code objects left out (and its positions:
    a mutation moves columns, not behaviour)."""
    consts = tuple(
        ("<code>", c.co_name) if isinstance(c, types.CodeType) else (type(c).__name__, repr(c))
        for c in code.co_consts
    )
    return (
        code.co_code,
        consts,
        code.co_names,
        code.co_varnames,
        code.co_freevars,
        code.co_cellvars,
        code.co_argcount,
        code.co_kwonlyargcount,
        code.co_flags,
        code.co_exceptiontable,
    )


class Unswappable(Exception):
    """The mutation is not inside a function body: it needs a fresh interpreter."""


class SameCode(Exception):
    """The mutant compiles to the very bytecode of the original: equivalent by construction."""


MODULE = ()  # the position of the module's own code in a plan


def plan_swap(original: str, mutated: str, filename: str) -> dict[tuple, types.CodeType]:
    """The code objects to put in place of the live ones: position -> mutated code.

    A mutation of the module's own statements (a constant, a table) comes back as the
    module's code at position ``MODULE``: ``patch_module`` applies it. Raises
    ``Unswappable`` for a class body (class attributes, dataclass defaults run once).
    """
    old = _code_paths(compile(original, filename, "exec", dont_inherit=True))
    new = _code_paths(compile(mutated, filename, "exec", dont_inherit=True))
    if old.keys() != new.keys():
        raise Unswappable("the mutation changed which functions exist")
    changed = [p for p in old if _own_shape(old[p]) != _own_shape(new[p])]
    if not changed:
        raise SameCode(filename)
    swaps: dict[tuple, types.CodeType] = {}
    for p in changed:
        if p == MODULE:
            swaps[MODULE] = new[MODULE]
            continue
        if not _is_function(old[p]):
            raise Unswappable("class body")
        # Every enclosing function up to the outermost changes too (its consts hold the
        # mutated child): a function created later from any of them gets the mutated code.
        for k in range(1, len(p) + 1):
            q = p[:k]
            if _is_function(old[q]):
                swaps[q] = new[q]
    if MODULE in swaps and len(swaps) > 1:
        raise Unswappable("a module-level statement and a function both changed")
    return swaps


def _is_data(v: Any) -> bool:
    # slices and ranges too: values compared by value (a record layout's fields), which
    # were left unpatched, so a mutant of one ran on the live layout and survived
    if v is None or isinstance(v, bool | int | float | complex | str | bytes | slice | range):
        return True
    if isinstance(v, tuple | list | set | frozenset):
        return all(_is_data(x) for x in v)
    if isinstance(v, dict):
        return all(_is_data(k) and _is_data(x) for k, x in v.items())
    np = sys.modules.get("numpy")
    return np is not None and isinstance(v, np.ndarray | np.generic)


def _same(a: Any, b: Any) -> bool:
    if type(a) is not type(b) and not _remade(type(a), type(b)):
        return False
    np = sys.modules.get("numpy")
    if np is not None and isinstance(a, np.ndarray):
        return bool(
            a.shape == b.shape and a.dtype == b.dtype
            and np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")
        )  # fmt: skip
    if isinstance(a, float):
        return a == b or (a != a and b != b)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return bool(a == b)


def _remade(a: type, b: type) -> bool:
    """Whether ``b`` is the class ``a`` made again by the mutant's module code (a
    NamedTuple of the module): its values are then compared, not its class's identity,
    so an unchanged table of them is not patched in as a change."""
    return (
        a.__module__ == b.__module__ and a.__qualname__ == b.__qualname__
        and issubclass(a, tuple) and issubclass(b, tuple)
    )  # fmt: skip


def patch_module(filename: str, mutated: types.CodeType) -> int:
    """Run the mutated module code in a fresh namespace and put every value it changed
    into the live module: its data names (also where another module imported them by the
    same name), the defaults of its functions, the data attributes of its classes and
    their methods' defaults (a dataclass field's default is its ``__init__``'s). The
    number of values changed; 0 when the change reached nothing this can patch."""
    mod = next(
        (m for m in list(sys.modules.values()) if getattr(m, "__file__", None) == filename),
        None,
    )
    if mod is None:
        return 0
    ns: dict[str, Any] = {
        "__name__": mod.__name__, "__file__": filename, "__package__": mod.__package__,
        "__spec__": mod.__spec__, "__builtins__": __builtins__,
    }  # fmt: skip
    exec(mutated, ns)  # the mutant's own module code
    n = 0
    live = vars(mod)
    for name, old in list(live.items()):
        if name.startswith("__") or name not in ns:
            continue
        new = ns[name]
        if _is_data(old):
            if not _same(old, new):
                live[name] = new
                for other in list(sys.modules.values()):
                    d = getattr(other, "__dict__", None)
                    if isinstance(d, dict) and d is not live and d.get(name) is old:
                        d[name] = new
                n += 1
        elif isinstance(old, types.FunctionType) and isinstance(new, types.FunctionType):
            n += _patch_defaults(old, new)
        elif isinstance(old, type) and isinstance(new, type):
            if _class_shape(old) != _class_shape(new):
                # slots, a dataclass's frozen/order/eq, bases: the class itself changed,
                # which no in-place patch can give the live class and its instances
                raise ValueError(f"{name}: the class's shape changed; not patchable in place")
            for attr, value in list(vars(old).items()):
                other = vars(new).get(attr)
                if _is_data(value) and not attr.startswith("__"):
                    if other is not None and not _same(value, other):
                        setattr(old, attr, other)
                        n += 1
                elif isinstance(value, types.FunctionType):
                    if isinstance(other, types.FunctionType):
                        n += _patch_defaults(value, other)
    return n


def _class_shape(cls: type) -> tuple[Any, ...]:
    """What makes a class the class it is, beyond the values patch_module can set: its
    attribute names (slots add member descriptors and drop ``__dict__``), its dataclass
    parameters, its bases and its metaclass."""
    params = getattr(cls, "__dataclass_params__", None)
    return (
        sorted(vars(cls)), repr(params) if params is not None else None,
        tuple(b.__qualname__ for b in cls.__bases__), type(cls).__qualname__,
    )  # fmt: skip


def _patch_defaults(old: types.FunctionType, new: types.FunctionType) -> int:
    n = 0
    if not _same(old.__defaults__, new.__defaults__):
        old.__defaults__ = new.__defaults__
        n += 1
    if not _same(old.__kwdefaults__, new.__kwdefaults__):
        old.__kwdefaults__ = new.__kwdefaults__
        n += 1
    return n


def _is_function(code: types.CodeType) -> bool:
    # CO_OPTIMIZED (0x0001): functions, lambdas, comprehensions; not class bodies or modules.
    return bool(code.co_flags & 0x0001)


def live_functions(filename: str) -> list[types.FunctionType]:
    """Every function object alive in this process whose code comes from ``filename``."""
    return [
        o
        for o in gc.get_objects()
        if isinstance(o, types.FunctionType) and o.__code__.co_filename == filename
    ]


def apply_swap(
    functions: list[types.FunctionType],
    original: str,
    filename: str,
    swaps: dict[tuple, types.CodeType],
) -> int:
    """Put the mutated code into the live functions; the number of functions changed."""
    if MODULE in swaps:
        return patch_module(filename, swaps[MODULE])
    old = _code_paths(compile(original, filename, "exec", dont_inherit=True))
    # Keyed by name and first line, and checked by what the code does.
    by_place = {(code.co_qualname, code.co_firstlineno): p for p, code in old.items()}
    n = 0
    for f in functions:
        p = by_place.get((f.__code__.co_qualname, f.__code__.co_firstlineno))
        if p is not None and p in swaps and _own_shape(f.__code__) == _own_shape(old[p]):
            f.__code__ = swaps[p]
            n += 1
    return n


# --------------------------------------------------------------------------- module values


def _bound(stmt: ast.stmt) -> set[str] | None:
    """The names a module-level statement binds; None when it is not a plain binding."""
    if isinstance(stmt, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
        return {stmt.name}
    targets: list[ast.expr]
    if isinstance(stmt, ast.Assign):
        targets = list(stmt.targets)
    elif isinstance(stmt, ast.AnnAssign | ast.AugAssign):
        targets = [stmt.target]
    else:
        return None
    names: set[str] = set()
    for t in targets:
        for node in ast.walk(t):
            if isinstance(node, ast.Name):
                names.add(node.id)
    return names or None


def _read_outside_functions(stmt: ast.stmt) -> set[str]:
    """Names a statement reads when it runs at import: not inside a function's body."""
    out: set[str] = set()
    todo: list[ast.AST] = [stmt]
    while todo:
        node = todo.pop()
        if isinstance(node, ast.Name):
            out.add(node.id)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            todo += [*node.decorator_list, node.args]
            if node.returns is not None:
                todo.append(node.returns)
            continue
        if isinstance(node, ast.Lambda):
            todo.append(node.args)
            continue
        todo += list(ast.iter_child_nodes(node))
    return out


def module_value_names(text: str, line: int) -> set[str] | None:
    """What a mutation of the module-level statement at ``line`` can change: the names it
    binds and every later module-level name computed from them. None: anything."""
    body = ast.parse(text).body
    at = [i for i, st in enumerate(body) if st.lineno <= line <= (st.end_lineno or st.lineno)]
    if not at:
        return None
    first = _bound(body[at[0]])
    if first is None:
        return None
    names = set(first)
    for st in body[at[0] + 1 :]:
        bound = _bound(st)
        if bound and _read_outside_functions(st) & names:
            names |= bound
    return names


def _code_lines(code: types.CodeType) -> set[int]:
    lines = {ln for _, _, ln in code.co_lines() if ln is not None}
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            lines |= _code_lines(c)
    return lines


_READS = {"LOAD_GLOBAL", "LOAD_NAME", "LOAD_ATTR", "LOAD_METHOD", "LOAD_FROM_DICT_OR_GLOBALS"}


def _reading_lines(code: types.CodeType, names: set[str]) -> set[int]:
    """The lines where ``code`` (or a code nested in it) loads one of ``names``."""
    lines: set[int] = set()
    for ins in dis.get_instructions(code):
        if ins.opname in _READS and ins.argval in names and ins.positions is not None:
            if ins.positions.lineno is not None:
                lines.add(ins.positions.lineno)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            lines |= _reading_lines(c, names)
    return lines


def readers(functions: list[types.FunctionType], names: set[str]) -> set[int]:
    """The lines that read one of ``names`` (a global, an attribute of that name), and
    every line of the methods of a class named there."""
    lines: set[int] = set()
    for f in functions:
        if f.__qualname__.split(".")[0] in names:
            lines |= _code_lines(f.__code__)
        else:
            lines |= _reading_lines(f.__code__, names)
    return lines


def _is_test_module(name: str) -> bool:
    parts = name.split(".")
    return parts[0] in ("tests", "conftest") or parts[-1].startswith("test_")


def imported_elsewhere(filename: str, names: set[str]) -> bool:
    """Whether a module other than the file's own and the tests' binds one of ``names``
    to the very object the file does (``from .bed import CEILING``): its lines are not
    traced, so the mutant must run against every test."""
    mod = next(
        (m for m in list(sys.modules.values()) if getattr(m, "__file__", None) == filename),
        None,
    )
    if mod is None:
        return True
    own = vars(mod)
    for other in list(sys.modules.values()):
        d = getattr(other, "__dict__", None)
        name = getattr(other, "__name__", "") or ""
        if not isinstance(d, dict) or d is own or _is_test_module(name):
            continue
        if any(n in own and n in d and d[n] is own[n] for n in names):
            return True
    return False


# --------------------------------------------------------------------------- statements


def statement_spans(text: str) -> list[tuple[int, int]]:
    """For each line, the span of lines of the innermost statement holding it (the header
    of a compound statement: ``if a <\\n b:`` is one span)."""
    spans: list[tuple[int, int]] = []
    for node in ast.walk(ast.parse(text)):
        if not isinstance(node, ast.stmt):
            continue
        end = node.end_lineno or node.lineno
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.stmt):
            end = max(node.lineno, body[0].lineno - 1)
        spans.append((node.lineno, end))
    return spans


def span_of(line: int, spans: list[tuple[int, int]]) -> tuple[int, int]:
    best = (line, line)
    for lo, hi in spans:
        if lo <= line <= hi and (best == (line, line) or hi - lo < best[1] - best[0]):
            best = (lo, hi)
    return best


# --------------------------------------------------------------------------- tracing


# A traced line is kept as one int: the file's index in the job times LINE_BASE, plus the
# line number.
LINE_BASE = 1_000_000


class Tracer:
    """Lines of the job's files run while each test (and each wider fixture) is set up or
    runs, each as ``index * LINE_BASE + line``."""

    def __init__(self, filenames: list[str]) -> None:
        self.index = {f: i for i, f in enumerate(filenames)}
        self.sinks: list[set[int]] = []
        self.collection: set[int] = set()
        self._locals = [self._make_local(i * LINE_BASE) for i in range(len(filenames))]

    def _make_local(self, offset: int) -> Any:
        def local(frame: types.FrameType, event: str, arg: Any) -> Any:
            if event == "line":
                for sink in self.sinks:
                    sink.add(offset + frame.f_lineno)
            return local

        return local

    def _global(self, frame: types.FrameType, event: str, arg: Any) -> Any:
        i = self.index.get(frame.f_code.co_filename)
        if i is None:
            return None
        for sink in self.sinks:
            sink.add(i * LINE_BASE + frame.f_lineno)
        return self._locals[i]

    def start(self) -> None:
        sys.settrace(self._global)
        threading.settrace(self._global)

    def stop(self) -> None:
        sys.settrace(None)
        threading.settrace(None)  # type: ignore[arg-type]


def _drop(sinks: list[set[int]], sink: set[int]) -> None:
    """Take ``sink`` itself out of ``sinks`` (by identity: list.remove compares sets by
    value, and would take out an equal one, say another empty set)."""
    for i, s in enumerate(sinks):
        if s is sink:
            del sinks[i]
            return


class TracedTimeout(Exception):
    """A test phase ran longer than the traced baseline allows."""


class _Spawns:
    """Marks the running test (or the wider fixture being set up) when it starts a process
    (subprocess, fork, multiprocessing), and whether tools/mutants_child.py's hook can
    trace that process: its owner, its pid and that verdict go to ``events``."""

    def __init__(self) -> None:
        self.current: str | None = None
        self.tests: set[str] = set()
        self.active: list[int] = []  # the wider fixtures being set up (ids of fixturedefs)
        self.fixtures: set[int] = set()  # those that started a process (a Dask cluster)
        self.events: list[tuple[str, int | None, bool]] = []  # owner, pid, traceable

    def owner(self) -> str | None:
        """``f:<fixture id>`` while a wider fixture is set up, else ``t:<test id>``."""
        if self.active:
            return f"f:{self.active[-1]}"
        return None if self.current is None else f"t:{self.current}"

    def _mark(self) -> str | None:
        if self.current is not None:
            self.tests.add(self.current)
        self.fixtures.update(self.active)
        return self.owner()

    def install(self) -> None:
        def report(pid: int | None, verdict: bool | None) -> None:
            owner = self._mark()
            if owner is not None and verdict is not None:  # None: it runs no Python
                self.events.append((owner, pid, verdict))

        # A fork of this traced process traces into memory the fork does not give back.
        mutants_child.watch_spawns(report, fork_traced=False)

    def untraced_owners(self, traces: dict[int, tuple[str, set[int], bool]]) -> set[str]:
        """The owners of a process the hook did not follow: not traceable, a Python child
        that left no file, or a traced child that started one it could not follow."""
        out = {o for o, pid, ok in self.events if not ok or pid not in traces}
        out |= {owner for owner, _, untraced in traces.values() if untraced}
        return out


# --------------------------------------------------------------------------- running


def _run_items(session: pytest.Session, items: list[pytest.Item]) -> bool:
    """Run ``items`` in order, stopping at the first failure; True when one failed."""
    for i, item in enumerate(items):
        nextitem = items[i + 1] if i + 1 < len(items) else None
        item.config.hook.pytest_runtest_protocol(item=item, nextitem=nextitem)
        if session.testsfailed:
            return True
    return False


def _to_log(path: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


_CHILD: list[int] = []  # the fork running now, killed with its group when the job is stopped


def _stop(signum: int, frame: Any) -> None:
    for pid in _CHILD:
        try:
            os.killpg(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    raise SystemExit(128 + signum)


def _repair_thread_pools() -> list[str]:
    """In a fork: give fresh state to every thread pool whose workers were threads of the
    parent. A fork keeps only the forking thread, but a ``ThreadPoolExecutor`` still counts
    its parent's workers and so starts none: work submitted to it waits forever. Dask's
    ``Dask-Offload`` pool is one (every LocalCluster after the first in a process hung in
    the forks of the archive tests, which the timed baseline had run in the parent). The
    names of the pools repaired."""
    import concurrent.futures.thread as cft
    import queue

    repaired = []
    for pool in gc.get_objects():
        if not isinstance(pool, cft.ThreadPoolExecutor) or not pool._threads:
            continue
        if any(t.is_alive() for t in pool._threads):  # a thread of this process
            continue
        pool._threads = set()
        pool._idle_semaphore = threading.Semaphore(0)
        pool._shutdown_lock = threading.Lock()
        pool._work_queue = queue.SimpleQueue()  # its items were the parent's pending work
        repaired.append(pool._thread_name_prefix or "ThreadPoolExecutor")
    return repaired


def _fork(log: Path, body: Callable[[], int]) -> int:
    """Run ``body`` in a forked child, in a process group of its own, its output to
    ``log``; the child's exit code is what ``body`` returns (3 when it raises). The pid."""
    pid = os.fork()
    if pid == 0:  # child
        code = 3
        try:
            os.setpgid(0, 0)
            _to_log(str(log))
            repaired = _repair_thread_pools()
            if repaired:
                os.write(2, f"mutants_fork: thread pools reset in the fork: {repaired}\n".encode())
            code = body()
        except BaseException:
            traceback.print_exc()
        finally:
            os._exit(code)
    return pid


def _wait(pid: int, timeout: float) -> int | None:
    """The child's exit code (a signal counts as a failure: 1), or None after ``timeout``."""
    deadline = time.monotonic() + timeout
    _CHILD[:] = [pid]
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            _CHILD.clear()
            # A group member the tests started may outlive the child: end it too.
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            return os.waitstatus_to_exitcode(status) if os.WIFEXITED(status) else 1
        if time.monotonic() > deadline:
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(pid, 0)
            _CHILD.clear()
            return None
        time.sleep(0.01)


class MutantJob:
    def __init__(self, job: dict[str, Any]) -> None:
        self.job = job
        self.sources: list[dict[str, Any]] = job["sources"]
        self.filenames = [str(Path(src["source"]).resolve()) for src in self.sources]
        self.originals = [Path(f).read_text(encoding="utf-8") for f in self.filenames]
        self.tracer = Tracer(self.filenames)
        self._use(0)
        self.results = Path(job["results"])
        self.workdir = Path(job["workdir"])
        self.collect_seconds = 0.0
        self.collected_by: dict[str, set[int]] = {}  # test file -> lines its collection ran
        self._texts: dict[str, str] = {}
        # id(fixturedef) -> [fixturedef, lines its setup ran, seconds]: wider-scoped ones
        self.wide: dict[int, list[Any]] = {}
        self.fresh_timeout = 600.0
        self.first_failed = ""
        self._doctest_globs: dict[str, dict[str, Any]] = {}  # doctest item -> its globals

    def _use(self, k: int) -> None:
        """Make the job's ``k``-th file the one under mutation."""
        self.k = k
        self.offset = k * LINE_BASE
        self.source = Path(self.filenames[k])
        self.filename = self.filenames[k]
        self.original = self.originals[k]
        self.fresh_cmd: list[str] = self.sources[k]["fresh_cmd"]

    def _mine(self, lines: set[int]) -> set[int]:
        """The lines of ``lines`` in the file under mutation, as its own line numbers."""
        return {x - self.offset for x in lines if self.offset <= x < self.offset + LINE_BASE}

    # The collection runs traced: a line run while collecting (a parametrize list built
    # with the code under test) is fixed before any fork, so its mutants run fresh.
    @pytest.hookimpl(hookwrapper=True)
    def pytest_collection(self, session: pytest.Session) -> Any:
        self.tracer.sinks = [self.tracer.collection]
        t0 = time.monotonic()
        self.tracer.start()
        try:
            yield
        finally:
            self.tracer.stop()
            self.tracer.sinks = []
            self.collect_seconds = time.monotonic() - t0

    # A doctest runs only once per process: doctest's runner clears the example's globals
    # when it ends. The globals are kept at collection and put back before each run, from the
    # live module (a fork's module values, patched), so that the forks run them as the first
    # run did (a doctest re-run with empty globals fails on its first name: a false kill).
    @pytest.hookimpl(tryfirst=True)
    def pytest_collection_modifyitems(
        self, session: pytest.Session, config: pytest.Config, items: list[pytest.Item]
    ) -> None:
        for item in items:
            dtest = getattr(item, "dtest", None)
            if dtest is not None:
                self._doctest_globs[item.nodeid] = dict(dtest.globs)

    @pytest.hookimpl(tryfirst=True)
    def pytest_runtest_setup(self, item: pytest.Item) -> None:
        saved = self._doctest_globs.get(item.nodeid)
        dtest = getattr(item, "dtest", None)
        if saved is None or dtest is None:
            return
        dtest.globs.clear()
        dtest.globs.update(saved)
        live = sys.modules.get(str(saved.get("__name__", "")))
        if live is not None:
            dtest.globs.update(vars(live))

    # Which test file's collection ran which line: a line run while collecting one test
    # file (its parametrize lists) needs a fresh run of that file, not of all of them.
    @pytest.hookimpl(hookwrapper=True)
    def pytest_make_collect_report(self, collector: pytest.Collector) -> Any:
        path = getattr(collector, "path", None)
        if not isinstance(collector, (pytest.Module, pytest.Class)) or path is None:
            yield
            return
        sink = self.collected_by.setdefault(str(path), set())
        self.tracer.sinks.append(sink)
        try:
            yield
        finally:
            _drop(self.tracer.sinks, sink)

    def _emit(self, record: dict[str, Any]) -> None:
        if "index" in record:
            record["file"] = self.k
        with self.results.open("a", encoding="utf-8") as f:
            f.write(json.dumps(record) + "\n")

    def _baseline(self, session: pytest.Session) -> dict[str, Any] | None:
        """Run every test unmutated twice: traced in a fork (which test, and which wider
        fixture, runs which line), then untraced here, where it must pass and where the
        session-scoped fixtures it sets up stay cached for every mutant's fork (a fork
        whose mutant reaches a fixture's lines sets that fixture up again). Tracing slows
        the tests several times; a test that fails only traced (it measures its own wall
        time) has no coverage to go by and runs against every mutant."""
        items = list(session.items)
        out = self.workdir / "baseline.json"
        log = self.workdir / "baseline.log"

        def traced() -> int:
            self._traced(session, items, out)
            return 0

        pid = _fork(log, traced)
        rc = _wait(pid, float(self.job.get("baseline_timeout", 7200)))
        if rc != 0:
            tail = log.read_text(encoding="utf-8", errors="replace")[-4000:]
            self._emit({"error": f"the traced baseline stopped (exit {rc})", "log": tail})
            return None
        traced: dict[str, Any] = json.loads(out.read_text(encoding="utf-8"))
        seconds, fixture_seconds = self._timed(session, items)
        if session.testsfailed:
            self._emit(
                {"error": f"the unmutated tests do not pass ({self.first_failed} failed, its "
                 "report is in the run's output)", "log": ""}
            )  # fmt: skip
            return None
        by_id = {id(d): d for item in items for d in self._wide_of(item)}
        for k, lines in traced["fixtures"].items():
            d = by_id.get(int(k))
            if d is not None:
                self.wide[int(k)] = [d, set(lines), fixture_seconds.get(int(k), 0.0)]
        # A wider fixture that started processes (a Dask LocalCluster and its workers) is
        # not kept for the forks: its workers imported the unmutated code, and a fork would
        # share the parent's sockets to them. It is torn down here, so that each fork that
        # needs it starts its own, whose processes import the mutated file from disk. The
        # lines its processes ran (tools/mutants_child.py) are the fixture's, so a test
        # that uses it runs for the mutants of those lines; when a process of it was not
        # followed, every test that uses it runs against every mutant.
        spawning = {k for k in traced.get("spawning_fixtures", []) if k in by_id}
        untraced = set(traced.get("untraced_fixtures", spawning))
        self._teardown([by_id[k] for k in spawning])
        spawns = set(traced["spawns"]) | set(traced["failed"])
        covered: dict[str, list[int]] = {}
        cost: dict[str, float] = {}
        for item in items:
            lines = set(traced["tests"].get(item.nodeid, []))
            extra = 0.0
            for d in self._wide_of(item):
                if id(d) in untraced:  # its processes ran lines no hook saw
                    spawns.add(item.nodeid)
                entry = self.wide.get(id(d))
                if entry is not None:
                    lines |= entry[1]
                    if d.scope != "session" or id(d) in spawning:  # set up again in a fork
                        extra += entry[2]
            covered[item.nodeid] = sorted(lines)
            cost[item.nodeid] = seconds.get(item.nodeid, 1.0) + extra
        return {
            "covered": covered,
            "seconds": seconds,
            "cost": cost,
            "spawns": sorted(spawns),
            "collection": sorted(self.tracer.collection),
        }

    def _traced(self, session: pytest.Session, items: list[pytest.Item], out: Path) -> None:
        # The tests' Python children trace the job's files too (tools/mutants_child.py):
        # this is the traced baseline's own forked process, so the environment is its own.
        trace_dir = self.workdir / "child-traces"
        trace_dir.mkdir(exist_ok=True)
        os.environ[mutants_child.TRACE_DIR] = str(trace_dir)
        os.environ[mutants_child.FILES] = os.pathsep.join(self.tracer.index)
        tools = os.path.dirname(os.path.abspath(mutants_child.__file__))
        os.environ["PYTHONPATH"] = os.pathsep.join(
            [mutants_child.HOOK_DIR, tools, *filter(None, [os.environ.get("PYTHONPATH")])]
        )
        # A test that hands its child this process's sys.path as PYTHONPATH (the archive's
        # CLI tests) hands it the hook too.
        sys.path[:0] = [p for p in (mutants_child.HOOK_DIR, tools) if p not in sys.path]
        spawns = _Spawns()
        spawns.install()
        per_test: dict[str, set[int]] = {}
        per_fixture: dict[int, set[int]] = {}
        failed: list[str] = []
        tracer = self.tracer
        # A test may hang traced that passes untraced (a Dask cluster whose nanny misses its
        # heartbeats while every thread is traced): each phase of a test is given this long,
        # then interrupted; the test fails traced, and so runs against every mutant.
        limit = float(self.job.get("traced_test_timeout", 180.0))

        def interrupt(signum: int, frame: Any) -> None:
            raise TracedTimeout(f"over {limit:.0f} s traced")

        signal.signal(signal.SIGALRM, interrupt)

        class Hooks:
            @pytest.hookimpl(hookwrapper=True)
            def pytest_runtest_protocol(self, item: pytest.Item, nextitem: Any) -> Any:
                lines = per_test.setdefault(item.nodeid, set())
                tracer.sinks = [lines]
                spawns.current = item.nodeid
                os.environ[mutants_child.OWNER] = f"t:{item.nodeid}"
                before = session.testsfailed
                yield
                if session.testsfailed != before:
                    failed.append(item.nodeid)
                tracer.sinks = []
                spawns.current = None
                os.environ.pop(mutants_child.OWNER, None)

            @pytest.hookimpl(hookwrapper=True)
            def pytest_runtest_makereport(self, item: pytest.Item, call: Any) -> Any:
                signal.setitimer(signal.ITIMER_REAL, 0)  # a phase ended: the next one's clock
                yield
                if call.when != "teardown":
                    signal.setitimer(signal.ITIMER_REAL, limit)

            @pytest.hookimpl(hookwrapper=True)
            def pytest_runtest_logstart(self, nodeid: str, location: Any) -> Any:
                yield
                signal.setitimer(signal.ITIMER_REAL, limit)  # the setup phase's clock

            @pytest.hookimpl(hookwrapper=True)
            def pytest_fixture_setup(self, fixturedef: Any, request: Any) -> Any:
                if fixturedef.scope == "function":
                    yield
                    return
                sink = per_fixture.setdefault(id(fixturedef), set())
                tracer.sinks.append(sink)
                spawns.active.append(id(fixturedef))
                owner = os.environ.get(mutants_child.OWNER)
                os.environ[mutants_child.OWNER] = f"f:{id(fixturedef)}"
                try:
                    yield
                finally:
                    spawns.active.remove(id(fixturedef))
                    _drop(tracer.sinks, sink)
                    if owner is None:
                        os.environ.pop(mutants_child.OWNER, None)
                    else:
                        os.environ[mutants_child.OWNER] = owner

        session.config.pluginmanager.register(Hooks(), "nimscore-mutants-traced")
        tracer.start()
        for i, item in enumerate(items):  # every test, past a failure too
            nextitem = items[i + 1] if i + 1 < len(items) else None
            item.config.hook.pytest_runtest_protocol(item=item, nextitem=nextitem)
        tracer.stop()
        signal.setitimer(signal.ITIMER_REAL, 0)
        # What the children ran counts as their owner's; an owner with a child the hook
        # could not follow runs against every mutant, as before the hook.
        traces = mutants_child.read_traces(str(trace_dir))
        for owner, lines, _ in traces.values():
            if owner.startswith("t:"):
                per_test.setdefault(owner[2:], set()).update(lines)
            elif owner.startswith("f:") and owner[2:].isdigit():
                per_fixture.setdefault(int(owner[2:]), set()).update(lines)
        untraced = spawns.untraced_owners(traces)
        out.write_text(
            json.dumps(
                {
                    "tests": {k: sorted(v) for k, v in per_test.items()},
                    "fixtures": {str(k): sorted(v) for k, v in per_fixture.items()},
                    "spawns": sorted(t for t in spawns.tests if f"t:{t}" in untraced),
                    "spawning_fixtures": sorted(spawns.fixtures),
                    "untraced_fixtures": sorted(f for f in spawns.fixtures if f"f:{f}" in untraced),
                    "traced_children": len(traces),
                    "failed": failed,
                }
            ),
            encoding="utf-8",
        )

    def _timed(
        self, session: pytest.Session, items: list[pytest.Item]
    ) -> tuple[dict[str, float], dict[int, float]]:
        """The untraced run: each test's time and each wider fixture's setup time."""
        seconds: dict[str, float] = {}
        fixture_seconds: dict[int, float] = {}

        class Hooks:
            @pytest.hookimpl(hookwrapper=True)
            def pytest_runtest_protocol(self, item: pytest.Item, nextitem: Any) -> Any:
                t0 = time.monotonic()
                yield
                seconds[item.nodeid] = time.monotonic() - t0

            @pytest.hookimpl(hookwrapper=True)
            def pytest_fixture_setup(self, fixturedef: Any, request: Any) -> Any:
                t0 = time.monotonic()
                yield
                if fixturedef.scope != "function":
                    k = id(fixturedef)
                    fixture_seconds[k] = fixture_seconds.get(k, 0.0) + time.monotonic() - t0

        hooks = Hooks()
        session.config.pluginmanager.register(hooks, "nimscore-mutants-timed")
        try:
            for i, item in enumerate(items):
                # The last test hands over to the first, not to None: what it tears down
                # stops at the session, whose fixtures stay set up for the forks.
                nextitem = items[i + 1] if i + 1 < len(items) else items[0]
                item.config.hook.pytest_runtest_protocol(item=item, nextitem=nextitem)
                if session.testsfailed:
                    self.first_failed = item.nodeid
                    break
        finally:
            session.config.pluginmanager.unregister(hooks)
        return seconds, fixture_seconds

    @staticmethod
    def _wide_of(item: pytest.Item) -> list[Any]:
        info = getattr(item, "_fixtureinfo", None)
        return [
            d
            for defs in getattr(info, "name2fixturedefs", {}).values()
            for d in defs
            if d.scope != "function"
        ]

    @staticmethod
    def _teardown(defs: list[Any]) -> None:
        """Tear down the cached wider fixtures ``defs`` now, dependants first (pytest keeps
        a dependant's teardown among its dependency's finalizers)."""
        for d in defs:
            if d.cached_result is None:
                continue
            while d._finalizers:
                try:
                    d._finalizers.pop()()
                except BaseException as exc:  # a teardown error ends nothing
                    os.write(2, f"mutants_fork: teardown of {d.argname}: {exc!r}\n".encode())
            d.cached_result = None

    def _invalidate(self, lines: set[int]) -> None:
        """In a fork: forget every cached wider fixture whose setup ran one of ``lines``
        (or that uses one forgotten), so that the tests set it up again, mutated."""
        stale = {k for k, (d, ls, _) in self.wide.items() if ls & lines}
        changed = True
        while changed:
            changed = False
            names = {self.wide[k][0].argname for k in stale}
            for k, (d, _, _) in self.wide.items():
                if k not in stale and set(getattr(d, "argnames", ())) & names:
                    stale.add(k)
                    changed = True
        for k in stale:
            d = self.wide[k][0]
            d._finalizers.clear()
            d.cached_result = None

    @pytest.hookimpl(tryfirst=True)
    def pytest_runtestloop(self, session: pytest.Session) -> bool:
        if session.config.option.collectonly:
            return False
        items = list(session.items)
        base = self._baseline(session)
        if base is None:
            return True
        seconds: dict[str, float] = base["seconds"]
        factor = float(self.job["timeout_factor"])
        self.fresh_timeout = factor * (sum(seconds.values()) + self.collect_seconds + 5.0) + 30.0
        self._emit(
            {
                "baseline": sum(seconds.values()),
                "tests": len(items),
                "spawning": len(base["spawns"]),
                "always": sorted(base["spawns"]),  # the tests run against every mutant
            }
        )
        for k in range(len(self.sources)):
            self._use(k)
            self._run_file(session, items, base)
        return True

    def _run_file(self, session: pytest.Session, items: list[pytest.Item], base: dict) -> None:
        """Every mutant of the file under mutation (``_use``)."""
        covered = {t: self._mine(set(v)) for t, v in base["covered"].items()}
        cost: dict[str, float] = base["cost"]
        spawns = set(base["spawns"])
        at_collection = self._mine(set(base["collection"]))
        spans = statement_spans(self.original)
        functions = live_functions(self.filename)
        factor = float(self.job["timeout_factor"])
        floor = float(self.job.get("timeout_floor", 10.0))  # a fork's own start, at most
        deadline = self.job.get("deadline")
        for index, m in enumerate(self.sources[self.k]["mutants"]):
            if deadline is not None and time.monotonic() > deadline:  # --budget spent
                self._emit(
                    {"index": index, "outcome": "not run", "seconds": 0.0,
                     "mode": "budget spent", "tests": 0}
                )  # fmt: skip
                continue
            if self.job.get("fresh"):  # --fresh: the old way for every mutant, to compare
                t0 = time.monotonic()
                outcome = self._fresh(m, index)
                self._emit(
                    {"index": index, "outcome": outcome, "seconds": time.monotonic() - t0,
                     "mode": "fresh (--fresh)", "tests": -1}
                )  # fmt: skip
                continue
            lo, hi = span_of(int(m["line"]), spans)
            stmt = set(range(lo, hi + 1))
            t0 = time.monotonic()
            mode = "fork"
            collected = False  # the statement runs while the tests are collected
            try:
                try:
                    swaps = plan_swap(self.original, m["text"], self.filename)
                except SameCode:
                    self._emit(
                        {"index": index, "outcome": "equivalent", "seconds": 0.0,
                         "mode": "same bytecode", "tests": 0}
                    )  # fmt: skip
                    continue
                if MODULE not in swaps and stmt & at_collection:
                    collected = True
                    raise Unswappable("the line runs while the tests are collected")
            except Unswappable as why:
                mode = f"fresh ({why})"
                cmd = None
                if collected:
                    cmd = self._narrow_fresh(stmt & at_collection, stmt, covered, spawns, items)
                    if cmd is not None:
                        mode = "fresh, the test files that collect it and the tests that run it"
                outcome = self._fresh(m, index, cmd)
                tests = -1
            else:
                if MODULE in swaps:  # a module value: the tests that run a reader of it
                    mode = "fork, module value"
                    names = module_value_names(self.original, int(m["line"]))
                    if names is None or imported_elsewhere(self.filename, names):
                        chosen = items
                        reach = set(range(1, len(self.original.splitlines()) + 1))
                    else:
                        lines = reach = readers(functions, names)
                        chosen = [
                            it for it in items
                            if covered.get(it.nodeid, set()) & lines or it.nodeid in spawns
                            or self._mentions(it, names)
                        ]  # fmt: skip
                else:
                    reach = stmt
                    chosen = [
                        it for it in items
                        if covered.get(it.nodeid, set()) & stmt or it.nodeid in spawns
                    ]  # fmt: skip
                # The cheapest first (a test's own time and its module fixtures'), so that
                # a killed mutant is found by the first test that can.
                chosen.sort(key=lambda it: cost.get(it.nodeid, 1.0))
                tests = len(chosen)
                if not chosen:
                    outcome = "survived"
                else:
                    budget = sum(cost.get(it.nodeid, 1.0) for it in chosen)
                    reach = {self.offset + x for x in reach}
                    budget += sum(e[2] for e in self.wide.values() if e[1] & reach)
                    timeout = factor * budget + floor
                    outcome, mode = self._forked(
                        session, functions, swaps, m, chosen, reach, timeout, index, mode
                    )
            self._emit(
                {
                    "index": index,
                    "outcome": outcome,
                    "seconds": time.monotonic() - t0,
                    "mode": mode,
                    "tests": tests,
                }
            )

    def _mentions(self, item: pytest.Item, names: set[str]) -> bool:
        """Whether the test's own file names one of ``names`` (it imports or reads it)."""
        path = str(getattr(item, "path", ""))
        if path not in self._texts:
            try:
                self._texts[path] = Path(path).read_text(encoding="utf-8")
            except OSError:
                self._texts[path] = ""
        text = self._texts[path]
        return any(re.search(rf"\b{re.escape(n)}\b", text) for n in names)

    def _forked(
        self,
        session: pytest.Session,
        functions: list[types.FunctionType],
        swaps: dict[tuple, types.CodeType],
        m: dict[str, Any],
        chosen: list[pytest.Item],
        reach: set[int],
        timeout: float,
        index: int,
        mode: str,
    ) -> tuple[str, str]:
        """The outcome of one mutant run in a fork, and how it was run."""
        log = self.workdir / f"mutant-{self.k}-{index}.log"  # a module's files share the folder
        self.source.write_text(m["text"], encoding="utf-8")  # for the tests' own processes

        def mutant() -> int:
            if not apply_swap(functions, self.original, self.filename, swaps):
                os.write(2, b"mutants_fork: no live function holds the mutated code\n")
                return 4
            # From where the baseline left the setup (the first test's module) to the
            # first chosen test; then the fixtures the mutant reaches go.
            session._setupstate.teardown_exact(chosen[0])
            self._invalidate(reach)
            return 1 if _run_items(session, chosen) else 0

        try:
            rc = _wait(_fork(log, mutant), timeout)
        finally:
            self.source.write_text(self.original, encoding="utf-8")
        if rc in (3, 4):  # no live function holds the code (never imported), or the swap
            # itself failed: judge it in a fresh interpreter
            return self._fresh(m, index), "fresh (the fork could not apply it)"
        if rc is None:
            return "timeout", mode
        if rc != 0:
            log.unlink(missing_ok=True)
        return ("survived" if rc == 0 else "killed"), mode

    def _narrow_fresh(
        self,
        at_collection: set[int],
        stmt: set[int],
        covered: dict[str, set[int]],
        spawns: set[str],
        items: list[pytest.Item],
    ) -> list[str] | None:
        """A fresh pytest over only the test files whose collection ran ``at_collection``
        (their tests may be parametrized by it) and the other tests that ran ``stmt`` or
        start a process; None when some of those lines ran outside any test file's
        collection (a conftest, an import of the package): then every test runs."""
        files = []
        explained: set[int] = set()
        for path, lines in self.collected_by.items():
            mine = self._mine(lines) & at_collection
            if mine:
                files.append(path)
                explained |= mine
        if explained != at_collection:
            return None
        in_files = {str(Path(f).relative_to(self.job["root"])) for f in files}
        ids = [
            it.nodeid
            for it in items
            if it.nodeid.split("::", 1)[0] not in in_files
            and (covered.get(it.nodeid, set()) & stmt or it.nodeid in spawns)
        ]
        base = self.sources[self.k].get("fresh_base") or [sys.executable, "-m", "pytest", "-x"]
        rel = str(self.source.relative_to(self.job["root"]))
        doctests = ["--doctest-modules"] if any(i.startswith(rel + "::") for i in ids) else []
        return [*base, *doctests, *sorted(in_files), *ids]

    def _fresh(self, m: dict[str, Any], index: int, cmd: list[str] | None = None) -> str:
        cmd = cmd or self.fresh_cmd
        log = self.workdir / f"mutant-{self.k}-{index}.fresh.log"
        self.source.write_text(m["text"], encoding="utf-8")
        try:
            with log.open("wb") as out:
                try:
                    proc = subprocess.run(
                        cmd, cwd=self.job["root"], stdin=subprocess.DEVNULL, stdout=out,
                        stderr=subprocess.STDOUT, timeout=self.fresh_timeout,
                        start_new_session=True,
                    )  # fmt: skip
                except subprocess.TimeoutExpired:
                    return "timeout"
        finally:
            self.source.write_text(self.original, encoding="utf-8")
        return "survived" if proc.returncode == 0 else "killed"


def pytest_configure(config: pytest.Config) -> None:
    if _JOB:
        job = json.loads(Path(_JOB).read_text(encoding="utf-8"))
        config.pluginmanager.register(MutantJob(job), "nimscore-mutants-job")
        signal.signal(signal.SIGTERM, _stop)
