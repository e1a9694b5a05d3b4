"""Python processes for the tests without Python's start-up: each forked from a *zygote* that
has imported kt already.

A fresh ``kt-run`` of a 60-second schedule spends about 4 of its 5.5 s starting: importing
numba, Hydra, pandas and scikit-learn (whose scipy.stats parses hundreds of docstrings on
import). The tests start kt-run and small Python drivers of kt about a hundred times, so
``run(cmd, ...)``, a ``subprocess.run(cmd, capture_output=True, text=True, ...)`` for
``cmd = [console script of this venv, *args]``, ``[sys.executable, "-c", code, *args]`` or
``[sys.executable, script.py, *args]``, forks each from the zygote: a Python started once with
this environment that has imported ``kt.cli`` and ``kt.experiment`` and then only forks. A fork is
a process of its own, as a subprocess is: its own folder, environment, ``sys.argv`` and
``sys.path[0]`` (the script's folder; ``''`` for ``-c``), ``__main__`` module, stdin (the input
given, else ``/dev/null``), stdout and stderr (files), exit code (``-N`` when killed by signal N)
and interpreter shutdown (``atexit``, buffers flushed). It shares nothing with other runs or with
pytest: what it holds before its first line is what the imports made, as in a fresh process, but
for the order (a kt-run imports kt.experiment after Hydra has set up logging, the zygote before).

What a fork cannot change is what an interpreter reads when it starts. ``run`` forks only when
the environment asked for differs from the zygote's in ``KT_*``, ``HYDRA_FULL_ERROR`` or
``PYTEST_CURRENT_TEST`` alone (read when a run needs them, if at all), or in what the imports set
themselves (scikit-learn's ``KMP_*``, set in the fork as they would be). With any other
difference (``PYTHONPATH``, ``NUMBA_*``, BLAS threads), another interpreter, ``fresh=True``,
``KT_TEST_FRESH=1`` or no ``os.fork``, it starts a fresh process. tests/test_forked_run.py checks
a fork against the command started anew, tests/test_cli.py a forked kt-run against a fresh one.
"""

from __future__ import annotations

import atexit
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

# For each connection the zygote forks a waiter, which forks the process asked for and reports
# its pid and then its exit code; the zygote never waits (SIGCHLD ignored: the kernel reaps).
ZYGOTE = r"""
import json, os, runpy, signal, socket, sys, types
before = dict(os.environ)
import kt.cli, kt.experiment  # what every kt-run imports before its first job
set_on_import = {k: v for k, v in os.environ.items() if k not in before}  # scikit-learn's KMP_*

def become(request):
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    for key, value in set_on_import.items():  # as the imports would set them
        os.environ.setdefault(key, value)
    for fd, path, flags in ((0, request["stdin"], os.O_RDONLY),
                            (1, request["stdout"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC),
                            (2, request["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)):
        opened = os.open(path, flags, 0o644)
        os.dup2(opened, fd)
        os.close(opened)
    args = request["args"]
    if args[0] == "-c":
        sys.argv, sys.path[0] = ["-c", *args[2:]], ""
        main = types.ModuleType("__main__")
        sys.modules["__main__"] = main
        exec(compile(args[1], "<string>", "exec"), main.__dict__)
    else:
        sys.argv, sys.path[0] = list(args), os.path.dirname(os.path.realpath(args[0]))
        runpy.run_path(args[0], run_name="__main__")
    sys.exit(0)  # SystemExit and errors above end the process as they end python

def wait_for_one(connection):
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    request = json.loads(connection.makefile().readline())
    pid = os.fork()
    if pid == 0:
        connection.close()
        listener.close()
        become(request)
    connection.sendall(f"{pid}\n".encode())
    _, status = os.waitpid(pid, 0)
    connection.sendall(f"{os.waitstatus_to_exitcode(status)}\n".encode())
    os._exit(0)

listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
listener.bind(sys.argv[1])
listener.listen(64)
signal.signal(signal.SIGCHLD, signal.SIG_IGN)
print(json.dumps([before, set_on_import]), flush=True)
while True:
    connection, _ = listener.accept()
    if os.fork() == 0:
        wait_for_one(connection)
    connection.close()
"""

# Read by kt (or Hydra) when a run needs them, not when the interpreter starts; pytest's own.
FORKABLE_ENV = ("KT_", "HYDRA_FULL_ERROR", "PYTEST_CURRENT_TEST")


class Zygote:
    def __init__(self, env: dict):
        self.folder = tempfile.mkdtemp(prefix="kt-zygote-")  # short: a socket path has 108 bytes
        self.address = os.path.join(self.folder, "socket")
        self.errors = open(os.path.join(self.folder, "zygote.err"), "w+")
        self.process = subprocess.Popen([sys.executable, "-c", ZYGOTE, self.address],
                                        cwd=self.folder, env=env, stdin=subprocess.DEVNULL,
                                        stdout=subprocess.PIPE, stderr=self.errors, text=True)
        try:
            self.env, self.set_on_import = json.loads(self.process.stdout.readline())
        except json.JSONDecodeError:
            self.errors.seek(0)
            raise RuntimeError(f"the tests' zygote (tests/forked_run.py) did not start:\n"
                               f"{self.errors.read()}") from None
        self.count = 0
        self.lock = threading.Lock()

    def forkable(self, env: dict) -> bool:
        """Whether the interpreter started with ``env`` would have started as the zygote did."""
        env = {k: v for k, v in env.items() if self.set_on_import.get(k) != v}
        changed = {k for k in env.keys() | self.env.keys() if env.get(k) != self.env.get(k)}
        return all(key.startswith(FORKABLE_ENV) for key in changed)

    def run(self, cmd, args, cwd, env, timeout, input) -> subprocess.CompletedProcess:
        with self.lock:
            self.count += 1
            name = os.path.join(self.folder, f"run{self.count}")
        stdin = os.devnull
        if input is not None:
            stdin = f"{name}.in"
            Path(stdin).write_text(input)
        request = {"cwd": os.path.abspath(cwd or os.getcwd()), "env": env, "args": args,
                   "stdin": stdin, "stdout": f"{name}.out", "stderr": f"{name}.err"}
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as connection:
            connection.connect(self.address)
            connection.sendall((json.dumps(request) + "\n").encode())
            connection.settimeout(timeout)
            replies = connection.makefile()
            pid = int(replies.readline())
            try:
                code = replies.readline()
            except TimeoutError:
                os.kill(pid, 9)
                raise subprocess.TimeoutExpired(cmd, timeout) from None
        if not code:
            raise RuntimeError(f"the tests' zygote lost process {pid} running {cmd}")
        stdout, stderr = (Path(request[kind]).read_text() for kind in ("stdout", "stderr"))
        for kind in ("stdin", "stdout", "stderr"):
            if request[kind] != os.devnull:
                os.unlink(request[kind])
        return subprocess.CompletedProcess(cmd, int(code), stdout, stderr)

    def close(self) -> None:
        self.process.kill()
        self.process.wait()
        self.errors.close()
        for path in Path(self.folder).iterdir():
            path.unlink()
        os.rmdir(self.folder)


_ZYGOTE: list[Zygote] = []
_STARTING = threading.Lock()


def _python_args(cmd: list[str]) -> list[str] | None:
    """``cmd`` as the arguments of this interpreter (``-c CODE ...`` or ``SCRIPT ...``), None if
    it runs another program or this interpreter with options."""
    first = os.path.realpath(cmd[0])
    if first == os.path.realpath(sys.executable):
        rest = list(cmd[1:])
        if rest[:1] == ["-c"] and len(rest) > 1 or rest and not rest[0].startswith("-"):
            return rest
        return None
    try:
        with open(first, "rb") as script:
            shebang = script.readline().decode(errors="replace").strip()
    except OSError:
        return None
    return list(cmd) if shebang == f"#!{sys.executable}" else None


def run(cmd, cwd=None, env=None, timeout: float = 600.0, input: str | None = None,
        fresh: bool = False) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd, cwd=, env=, input=, capture_output=True, text=True, timeout=)``,
    forked from the zygote when it can be (module docstring)."""
    cmd = [str(part) for part in cmd]
    env = dict(os.environ if env is None else env)
    args = _python_args(cmd)
    fresh = (fresh or args is None or os.environ.get("KT_TEST_FRESH") == "1"
             or not hasattr(os, "fork"))
    if not fresh:
        with _STARTING:
            if not _ZYGOTE:
                base = {k: v for k, v in os.environ.items() if not k.startswith(FORKABLE_ENV)}
                _ZYGOTE.append(Zygote(base))
                atexit.register(_ZYGOTE[0].close)
        if _ZYGOTE[0].forkable(env):
            return _ZYGOTE[0].run(cmd, args, cwd, env, timeout, input)
    return subprocess.run(cmd, cwd=cwd, env=env, input=input, capture_output=True, text=True,
                          timeout=timeout)
