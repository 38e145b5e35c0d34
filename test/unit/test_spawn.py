"""rpr_sim.tools.spawn: a node forked by rpr-run (--spawn fork) gets what its entry point would (arguments,
environment, session, log, exit code, process name) and none of rpr-run's state (exit handlers, file
descriptors, signal handlers). The forks run in a fresh interpreter: this one may hold threads."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from rpr_sim.model.config import ConfigError
from rpr_sim.tools.spawn import check_fork_safe, entry_point_target

NODE_MODULE = '''
import json, os, signal, sys, time
from pathlib import Path

def report():
    out = {"argv": sys.argv, "env": dict(os.environ), "sid": os.getsid(0), "pid": os.getpid(),
           "comm": Path("/proc/self/comm").read_text().strip(),
           "cmdline": Path("/proc/self/cmdline").read_bytes().decode(), "executable": sys.executable,
           "sigterm": str(signal.getsignal(signal.SIGTERM)), "sigint": str(signal.getsignal(signal.SIGINT))}
    try:
        os.fstat(int(os.environ["INHERITED_FD"]))
        out["fd_open"] = True
    except OSError:
        out["fd_open"] = False
    print(json.dumps(out))
    print("to stderr", file=sys.stderr)
    sys.exit(3)

def returns():
    print("returned")

def raises():
    raise ValueError("a bad thing")

def sleeps():
    time.sleep(60)
'''

DRIVER = '''
import atexit, json, os, signal, subprocess, sys, time
from pathlib import Path
sys.path.insert(0, sys.argv[1])
import node_module as M
from rpr_sim.tools.spawn import fork_entry_point

tmp = Path(sys.argv[1])
atexit.register(lambda: (tmp / "atexit_ran_in").open("a").write(f"{os.getpid()}\\n"))
signal.signal(signal.SIGTERM, lambda *a: None)  # rpr-run's own handler: not the node's
fd = os.open(tmp / "held", os.O_WRONLY | os.O_CREAT)
env = {"PATH": os.environ["PATH"], "NODE_ONLY": "1", "INHERITED_FD": str(fd)}
res = {"parent_pid": os.getpid(), "parent_sid": os.getsid(0)}
argv = ["/some/bin/plant_with_a_long_name", "--ros-args", "-p", "x:=1"]
p = fork_entry_point(M.report, argv, tmp / "report.log", env)
res["report_code"] = p.wait(30)
res["codes"] = {name: fork_entry_point(getattr(M, name), [name], tmp / f"{name}.log", env).wait(30)
                for name in ("returns", "raises")}
s = fork_entry_point(M.sleeps, ["sleeps"], tmp / "sleeps.log", env)
res["running_poll"] = s.poll()
try:
    s.wait(0.05)
    res["timeout"] = False
except subprocess.TimeoutExpired:
    res["timeout"] = True
s.kill()
res["killed_code"] = s.wait(10)
s.send_signal(signal.SIGINT)  # after its exit: nothing to signal, no error
print(json.dumps(res))
'''


@pytest.fixture(scope="module")
def forked(tmp_path_factory) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("spawn")
    (tmp / "node_module.py").write_text(NODE_MODULE)
    (tmp / "driver.py").write_text(DRIVER)
    done = subprocess.run([sys.executable, str(tmp / "driver.py"), str(tmp)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    return tmp, json.loads(done.stdout.strip().splitlines()[-1])


def test_a_forked_node_gets_its_arguments_environment_session_log_and_exit_code(forked):
    tmp, res = forked
    log = (tmp / "report.log").read_text().splitlines()
    child = json.loads(log[0])
    assert log[1] == "to stderr"  # stdout and stderr both into the log, in order
    assert res["report_code"] == 3
    assert child["argv"] == ["/some/bin/plant_with_a_long_name", "--ros-args", "-p", "x:=1"]
    assert child["env"]["NODE_ONLY"] == "1" and set(child["env"]) == {"PATH", "NODE_ONLY", "INHERITED_FD"}
    assert child["sid"] == child["pid"] != res["parent_sid"]  # a session of its own, as start_new_session
    assert child["comm"] == "plant_with_a_lo"  # its executable's name, cut to the kernel's 15 bytes
    # ps -f and pgrep -f: the interpreter, the executable and its arguments, as the exec of a script shows
    assert child["cmdline"].rstrip("\0") == \
        f"{child['executable']} /some/bin/plant_with_a_long_name --ros-args -p x:=1", child["cmdline"]


def test_a_forked_node_keeps_nothing_of_the_parent(forked):
    tmp, res = forked
    child = json.loads((tmp / "report.log").read_text().splitlines()[0])
    assert child["fd_open"] is False  # the parent's other descriptors are closed, as Popen's close_fds
    assert child["sigterm"] == str(signal.SIG_DFL)  # the parent's handler reset, as an exec would
    assert "default_int_handler" in child["sigint"]
    ran = (tmp / "atexit_ran_in").read_text().split()
    assert ran == [str(res["parent_pid"])]  # the parent's exit handlers ran once, in the parent only


def test_a_forked_node_that_returns_raises_or_is_killed_reports_it(forked):
    tmp, res = forked
    assert res["codes"] == {"returns": 0, "raises": 1}
    assert (tmp / "returns.log").read_text() == "returned\n"
    text = (tmp / "raises.log").read_text()
    assert "Traceback" in text and "ValueError: a bad thing" in text
    assert res["running_poll"] is None and res["timeout"] is True and res["killed_code"] == -9


def test_a_fork_is_refused_naming_the_thread_that_makes_it_unsafe():
    ready, release = threading.Event(), threading.Event()
    t = threading.Thread(target=lambda: (ready.set(), release.wait(30)), name="busy-worker", daemon=True)
    t.start()
    ready.wait(10)
    try:
        with pytest.raises(RuntimeError, match=r"--spawn fork: .*thread busy-worker.*\(use --spawn exec\)"):
            check_fork_safe()
    finally:
        release.set()
        t.join(10)


def test_prepare_fork_loads_every_imported_message_type_support_once():
    """What each node would load at its first publisher of a type is loaded before the fork, once."""
    code = ("from sensor_msgs.msg import JointState\n"
            "from rpr_sim.tools.spawn import prepare_fork, fork_blockers\n"
            "assert type(JointState)._TYPE_SUPPORT is None\n"
            "n = prepare_fork(('rpr_sim.model.urdf',))\n"
            "import sys\n"
            "assert type(JointState)._TYPE_SUPPORT is not None and 'rpr_sim.model.urdf' in sys.modules\n"
            "assert prepare_fork(()) == 0, 'loaded twice'\n"
            "assert fork_blockers() == [], fork_blockers()\n"
            "print(n)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) >= 1


def test_the_entry_point_of_each_node_is_read_from_the_installed_metadata():
    assert entry_point_target("plant") == "rpr_sim.nodes.plant:main"
    assert entry_point_target("controller") == "rpr_controllers.nodes.base:main"
    with pytest.raises(LookupError, match="no console script 'no_such_node' in "):
        entry_point_target("no_such_node")


def test_an_unknown_spawn_mode_is_refused_before_anything_starts(tmp_path):
    from rpr_sim.tools.runner import run_graph

    with pytest.raises(ConfigError, match=r"--spawn: expected one of exec, fork, got 'thread'"):
        run_graph(None, tmp_path, "lockstep", spawn="thread")
    assert list(tmp_path.iterdir()) == []


def test_rpr_run_help_names_the_spawn_modes():
    done = subprocess.run([sys.executable, "-m", "rpr_sim.tools.runner", "--help"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0
    assert "--spawn {exec,fork}" in " ".join(done.stdout.split())
