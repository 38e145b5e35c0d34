"""``rpr-run --spawn fork``: start each node of the graph as a fork of rpr-run, its modules imported once.

A node started through its entry point imports numpy, rclpy, Pinocchio and the message modules
itself: 0.45-0.6 s of CPU per process, five processes a run, on two CPUs (docs/benchmarks.md,
"Start"). With ``--spawn fork``, rpr-run imports the nodes' modules once and forks each node from
itself before it makes any thread or rclpy context of its own; the child runs the ``main`` its entry
point names, with the same arguments, environment, session and log, and none of rpr-run's state:
its other file descriptors are closed, its exit handlers dropped and its signal handlers reset,
and it leaves by ``os._exit``. ``ps``, ``pgrep`` and ``top`` see what an exec shows: its process name
(/proc/<pid>/comm) is its executable's, its command line (/proc/<pid>/cmdline) the interpreter, the
executable and its arguments, separated by spaces instead of NULs (setproctitle). What differs from an
exec: /proc/<pid>/environ is not the node's (os.environ and getenv are).
"""

from __future__ import annotations

import atexit
import ctypes
import functools
import importlib
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import setproctitle

from rpr_interfaces.process import EXIT_FAILED, STOP_SIGNALS

#: how rpr-run starts the nodes: exec (their entry points) or fork (of itself, their modules imported once)
SPAWN_MODES = ("exec", "fork")
#: rpr-run's default (the command forks: it runs no thread before it starts the nodes); run_graph() and
#: run_scenario(), called from processes that may run threads, exec unless asked
DEFAULT_SPAWN = "fork"


class ForkedProcess:
    """A node forked by fork_entry_point, with the part of subprocess.Popen's interface rpr-run uses."""

    def __init__(self, pid: int, args: Sequence[str]) -> None:
        self.pid = pid
        self.args = list(args)
        self.returncode: int | None = None

    def _reap(self, flags: int) -> int | None:
        if self.returncode is not None:
            return self.returncode
        try:
            pid, status = os.waitpid(self.pid, flags)
        except ChildProcessError:  # reaped elsewhere: its code is lost
            self.returncode = EXIT_FAILED
            return self.returncode
        if pid == 0:
            return None
        self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def poll(self) -> int | None:
        return self._reap(os.WNOHANG)

    def wait(self, timeout: float | None = None) -> int:
        if timeout is None:
            code = self._reap(0)
            assert code is not None
            return code
        deadline = time.monotonic() + timeout
        delay = 0.0005
        while (code := self.poll()) is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise subprocess.TimeoutExpired(self.args, timeout)
            time.sleep(min(delay, left))
            delay = min(2 * delay, 0.02)
        return code

    def send_signal(self, signum: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, signum)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def entry_point_target(exe: str, distribution: str = "rpr_arm") -> str:
    """The target of ``distribution``'s console script ``exe``, ``"package.module:function"``, from its
    installed metadata. LookupError names what is missing."""
    scripts, where = console_scripts(distribution)
    if exe not in scripts:
        raise LookupError(f"no console script '{exe}' in {where}")
    return scripts[exe]


@functools.cache
def console_scripts(distribution: str) -> tuple[dict[str, str], str]:
    """(name -> target, where they were read) of an installed distribution: its ``entry_points.txt``,
    read directly (importlib.metadata takes 60 ms more)."""
    for entry in map(Path, sys.path):
        for meta in (*entry.glob(f"{distribution}-*.dist-info"), *entry.glob(f"{distribution}*.egg-info")):
            table = meta / "entry_points.txt"
            if table.is_file():
                return _console_scripts(table.read_text()), str(table)
    from importlib import metadata

    try:
        eps = metadata.distribution(distribution).entry_points
    except metadata.PackageNotFoundError:
        raise LookupError(f"{distribution} is not installed (try `make venv`)") from None
    return {e.name: e.value for e in eps if e.group == "console_scripts"}, f"{distribution}'s metadata"


def _console_scripts(text: str) -> dict[str, str]:
    scripts, group = {}, None
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("["):
            group = line.strip("[]").strip()
        elif group == "console_scripts" and "=" in line:
            name, _, target = line.partition("=")
            scripts[name.strip()] = target.strip()
    return scripts


#: what a node imports as it starts, beyond its entry point's module: rclpy's executors and node services,
#: the loader of the C type supports (which parses IDL: lark, empy) and the modules the nodes import lazily
NODE_START_MODULES = (
    "rclpy.executors", "rclpy.experimental.events_executor", "rclpy.serialization", "rclpy.task",
    "rcl_interfaces.srv", "type_description_interfaces.srv", "service_msgs.msg",
    "rosidl_generator_py.import_type_support_impl",
    "rpr_interfaces.shim", "rpr_sim.model.urdf", "rpr_sim.nodes.tf", "rpr_sim.world.contact",
    "rpr_sim.world.trajectories",
)


def prepare_fork(modules: Sequence[str] = NODE_START_MODULES) -> int:
    """Import ``modules``, load the C type support of every ROS message and service class imported so
    far, as each node would at its first publisher, subscription or service of a type (about 0.1 s of
    CPU a node), and fill inspect's table of module files, which rclpy's logger reads at a node's first
    log line (about 0.1 s, a realpath of every module): forked, the nodes find them ready. Returns how
    many type supports it loaded."""
    import inspect
    import re

    from rclpy.type_support import check_for_type_support

    for name in modules:
        importlib.import_module(name)
    loaded, new = 0, -1
    while new:  # a type support's import may import more message modules
        new = 0
        for name, module in list(sys.modules.items()):
            if module is None or not re.search(r"\.(msg|srv)$", name):
                continue
            for obj in list(vars(module).values()):
                meta = type(obj)
                if isinstance(obj, type) and hasattr(meta, "__import_type_support__") and \
                        getattr(meta, "_TYPE_SUPPORT", True) is None:
                    check_for_type_support(obj)
                    new += 1
        loaded += new
    inspect.getmodule(compile("", "<prepare_fork>", "exec"))  # a file it has not seen: it scans sys.modules
    return loaded


def fork_blockers() -> list[str]:
    """What makes a fork of this process unsafe for a node: a Python thread besides this one, or a DDS
    participant's threads (an rclpy context in use; its fork deadlocks in rclpy.init). OpenBLAS's
    workers are safe: it stops them across a fork (pthread_atfork)."""
    found = [f"thread {t.name}" for t in threading.enumerate() if t is not threading.current_thread()]
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        tasks = []
    for tid in tasks:
        try:
            comm = Path(f"/proc/self/task/{tid}/comm").read_text().strip()
        except OSError:
            continue
        if comm.startswith("dds."):
            found.append(f"DDS thread {comm}")
    return found


def check_fork_safe() -> None:
    """RuntimeError naming what makes this process unfit to fork the nodes (fork_blockers)."""
    found = fork_blockers()
    if found:
        raise RuntimeError(f"--spawn fork: this process cannot fork the nodes safely, it runs {', '.join(found[:4])}"
                           f"{' ...' if len(found) > 4 else ''} (use --spawn exec)")


def entry_point_main(target: str) -> Callable[..., object]:
    """The function of an entry point's target, ``"package.module:function"``, imported."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def fork_entry_point(main: Callable[..., object], argv: Sequence[str], log: Path, env: Mapping[str, str]
                     ) -> ForkedProcess:
    """Fork this process into one that runs ``main()`` with ``sys.argv = argv``, in a session of its own,
    its stdout and stderr to ``log``, its environment ``env``: what ``subprocess.Popen(argv, env=env,
    stdout=log, stderr=STDOUT, start_new_session=True)`` gives the entry point. RuntimeError when this
    process runs other threads (check_fork_safe): a fork keeps the caller's thread alone, with the locks
    the others held."""
    check_fork_safe()
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    pid = os.fork()
    if pid:
        os.close(fd)
        return ForkedProcess(pid, argv)
    code = EXIT_FAILED
    try:
        os.setsid()
        setproctitle.setproctitle(" ".join([sys.executable, *argv]))  # as the kernel shows a script's exec
        _set_process_name(Path(argv[0]).name)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.closerange(3, os.sysconf("SC_OPEN_MAX"))  # as Popen's close_fds: rpr-run's (its domain's lock) stay its own
        atexit._clear()  # and so do its exit handlers
        for s in STOP_SIGNALS:  # rpr-run's handlers, as an exec resets them; an ignored signal stays ignored
            if callable(signal.getsignal(s)) and signal.getsignal(s) is not signal.default_int_handler:
                signal.signal(s, signal.default_int_handler if s == signal.SIGINT else signal.SIG_DFL)
        os.environ.clear()
        os.environ.update(env)
        sys.argv = list(argv)
        try:
            main()
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_FAILED)
            if not isinstance(exc.code, int | None):
                print(exc.code, file=sys.stderr)
        atexit._run_exitfuncs()
    except BaseException:
        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


_PR_SET_NAME = 15


def _set_process_name(name: str) -> None:
    """/proc/self/comm (what ps, top and pgrep show without -f): the first 15 bytes of ``name``."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None).prctl(_PR_SET_NAME, ctypes.c_char_p(name.encode()[:15]), 0, 0, 0)
