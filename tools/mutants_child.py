"""Line tracing inside the tests' child processes, for the mutation job's traced baseline.

tools/mutants_fork.py traces which test runs which line of the file under mutation, but a
test that starts a process (``python -m nimscore ...``, a Dask ``LocalCluster``'s workers)
runs code the parent cannot see, so such a test used to run against every mutant. During
the traced baseline only, the parent puts ``tools/mutants_child_hook`` first on the
children's ``PYTHONPATH``; its ``sitecustomize`` calls :func:`start`, which traces the
job's files in the child and appends every line the child runs, the first time it runs it,
to ``<dir>/<pid>.lines`` (unbuffered, so a child that is killed has written every line it
ran). The file's first line names the test or the wider fixture the child was started
for (its *owner*, inherited through the environment); a process forked by a traced child
writes to the same file.

A spawn the hook cannot follow (a shell or a launcher such as ``timeout``, a Python started
with ``-I``, ``-E`` or ``-S``, an ``env`` without the hook, ``os.fork`` / ``os.system`` in
the parent) makes its owner *untraced*: its tests go on running against every mutant. A
program that runs no Python (an executable that is neither Python, a script with a Python
``#!`` line, a shell nor a launcher: ``mount``, ``ldconfig``) has nothing to trace. The
parent checks that every Python child it started left its file.
"""

from __future__ import annotations

import os
import shlex
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any

TRACE_DIR = "NIMSCORE_MUTANTS_CHILD_TRACE"  # where the children write their lines
FILES = "NIMSCORE_MUTANTS_CHILD_FILES"  # the job's files, os.pathsep-separated
OWNER = "NIMSCORE_MUTANTS_OWNER"  # "t:<test id>" or "f:<fixture id>"
HOOK_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "mutants_child_hook")
LINE_BASE = 1_000_000  # as tools/mutants_fork.py: file index * LINE_BASE + line
UNTRACED = b"untraced\n"


def _argv(args: Any, kwargs: Mapping[str, Any]) -> list[str] | None:
    """The child's argv as Popen will run it; None for a shell command line."""
    if kwargs.get("shell"):
        return None
    if isinstance(args, str | bytes | os.PathLike):
        argv = shlex.split(os.fsdecode(args)) if isinstance(args, str | bytes) else [args]
    else:
        argv = list(args)
    argv = [os.fsdecode(a) for a in argv]
    if kwargs.get("executable"):
        argv = [os.fsdecode(kwargs["executable"]), *argv[1:]]
    return argv


def is_python(exe: str) -> bool:
    """Whether ``exe`` is a Python interpreter (by name, or this one)."""
    if os.path.basename(exe).startswith("python"):
        return True
    try:
        return os.path.realpath(exe) == os.path.realpath(sys.executable)
    except (OSError, ValueError):
        return False


#: Programs that run another program given on their command line, and shells: a child of
#: theirs may be a Python the hook does not see.
LAUNCHERS = frozenset(
    "sh bash dash zsh ksh fish env timeout nice nohup stdbuf setsid taskset ionice sudo su "
    "runuser unshare script strace ltrace valgrind xvfb-run time xargs make".split()
)


def _which(exe: str, env: Mapping[str, str]) -> str | None:
    if os.sep in exe:
        return exe
    import shutil

    return shutil.which(exe, path=env.get("PATH", os.defpath))


def _runs_python(exe: str, env: Mapping[str, str]) -> bool | None:
    """True: a Python interpreter or a script run by one; None: a program that runs no
    Python (an ELF that is not Python, not a launcher); False: a shell or a launcher, or
    not found."""
    if is_python(exe):
        return True
    if os.path.basename(exe) in LAUNCHERS:
        return False
    path = _which(exe, env)
    if path is None:
        return False
    try:
        with open(path, "rb") as f:
            head = f.read(256)
    except OSError:
        return False
    if head.startswith(b"#!"):
        line = head[2:].split(b"\n", 1)[0].decode("utf-8", "replace").split()
        if any(os.path.basename(w).startswith("python") for w in line):
            return True
        return False  # a shell script, or another interpreter
    if os.path.basename(os.path.realpath(path)) in LAUNCHERS:
        return False
    return None


def popen_traceable(
    args: Any, kwargs: Mapping[str, Any], environ: Mapping[str, str]
) -> bool | None:
    """Whether a ``subprocess.Popen(args, **kwargs)`` child will load the hook: True; None
    when it runs no Python at all (``mount``, ``ldconfig``); False when it may run Python
    the hook does not see (a shell, a launcher, a Python started with ``-I``, ``-E`` or
    ``-S``, an environment without the hook)."""
    argv = _argv(args, kwargs)
    if not argv:
        return False
    env = kwargs.get("env")
    if env is None:
        env = environ
    env = {os.fsdecode(k): os.fsdecode(v) for k, v in env.items()}
    runs = _runs_python(argv[0], env)
    if runs is not True:
        return runs
    for a in argv[1:]:
        if not a.startswith("-") or a in ("-c", "-m"):
            break
        if a.startswith("--"):
            continue
        if set(a[1:]) & set("IES"):
            return False
    return bool(env.get(TRACE_DIR)) and HOOK_DIR in env.get("PYTHONPATH", "").split(os.pathsep)


def read_traces(folder: str) -> dict[int, tuple[str, set[int], bool]]:
    """pid -> (owner, lines, untraced) of every child's file in ``folder``."""
    out: dict[int, tuple[str, set[int], bool]] = {}
    for name in os.listdir(folder):
        if not name.endswith(".lines"):
            continue
        with open(os.path.join(folder, name), "rb") as f:
            rows = f.read().split(b"\n")
        owner = rows[0].decode("utf-8", "replace").removeprefix("owner ") if rows else ""
        lines: set[int] = set()
        untraced = False
        for r in rows[1:]:
            if r.isdigit():
                lines.add(int(r))
            elif r + b"\n" == UNTRACED:
                untraced = True
        out[int(name.removesuffix(".lines"))] = (owner, lines, untraced)
    return out


def start(environ: Mapping[str, str] | None = None) -> bool:
    """Trace this process's run of the job's files (from ``sitecustomize``); False when the
    environment does not ask for it."""
    env = os.environ if environ is None else environ
    folder = env.get(TRACE_DIR)
    if not folder:
        return False
    files: Sequence[str] = [f for f in env.get(FILES, "").split(os.pathsep) if f]
    index = {f: i for i, f in enumerate(files)}
    index.update({os.path.realpath(f): i for i, f in enumerate(files)})
    known: dict[str, int | None] = {}  # co_filename -> file index, or None: not a job file
    try:
        fd = os.open(
            os.path.join(folder, f"{os.getpid()}.lines"), os.O_WRONLY | os.O_CREAT | os.O_APPEND,
            0o600,
        )  # fmt: skip
    except OSError:  # another user's child (``user=``): no file, so the parent counts it untraced
        return False
    os.write(fd, f"owner {env.get(OWNER, '')}\n".encode())
    seen: set[int] = set()

    def record(key: int) -> None:
        if key not in seen:
            seen.add(key)
            os.write(fd, b"%d\n" % key)

    def make_local(offset: int) -> Any:
        def local(frame: Any, event: str, arg: Any) -> Any:
            if event == "line":
                record(offset + frame.f_lineno)
            return local

        return local

    locals_ = [make_local(i * LINE_BASE) for i in range(len(files))]

    def glob(frame: Any, event: str, arg: Any) -> Any:
        name = frame.f_code.co_filename
        if name in known:
            i = known[name]
        else:  # a relative sys.path entry gives a relative co_filename
            i = known[name] = index.get(name, index.get(os.path.realpath(name)))
        if i is None:
            return None
        record(i * LINE_BASE + frame.f_lineno)
        return locals_[i]

    def mark(pid: int | None, verdict: bool | None) -> None:
        if verdict is False:  # a process the hook cannot follow: this file's owner is untraced
            os.write(fd, UNTRACED)

    watch_spawns(mark, fork_traced=True)
    sys.settrace(glob)
    threading.settrace(glob)
    return True


def watch_spawns(report: Callable[[int | None, bool | None], None], *, fork_traced: bool) -> None:
    """Call ``report(pid, verdict)`` for every process this one starts: ``verdict`` is
    :func:`popen_traceable`'s (True: a Python child that loads the hook; None: it runs no
    Python; False: not followed), ``pid`` None when it is not known before the start.

    ``fork_traced``: whether a fork of this process goes on tracing. A traced child's does
    (its tracer writes the same file); the traced baseline's does not (its lines go to
    memory the fork does not give back). A multiprocessing ``spawn`` is a new interpreter
    with the hook in its inherited environment; a ``forkserver``'s children would trace
    under the owner of whoever started the server, so they are not followed.
    """
    import multiprocessing.process
    import subprocess

    init = subprocess.Popen.__init__

    def popen_init(obj: Any, args: Any, *a: Any, **kw: Any) -> None:
        init(obj, args, *a, **kw)
        report(obj.pid, False if a else popen_traceable(args, kw, os.environ))

    def before(fn: Any, verdict: bool) -> Any:
        def wrapper(*a: Any, **kw: Any) -> Any:
            report(None, verdict)
            return fn(*a, **kw)

        return wrapper

    mp_start = multiprocessing.process.BaseProcess.start

    def process_start(obj: Any) -> None:
        mp_start(obj)
        kind = type(getattr(obj, "_popen", None)).__module__
        report(
            obj.pid, kind.endswith("spawn_posix") or (kind.endswith("popen_fork") and fork_traced)
        )

    subprocess.Popen.__init__ = popen_init  # type: ignore[method-assign]
    multiprocessing.process.BaseProcess.start = process_start  # type: ignore[method-assign]
    os.fork = before(os.fork, fork_traced)
    os.system = before(os.system, False)
    if hasattr(os, "posix_spawn"):
        os.posix_spawn = before(os.posix_spawn, False)
