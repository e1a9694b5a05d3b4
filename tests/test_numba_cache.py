"""kt/numba_cache.py: numba's cache index is locked while saved and loaded, and a kernel cached
from other kt kernel sources is never loaded, whichever process saved it and wherever numba keeps
it; an edit of a file no kernel is compiled from keeps the cache."""

import fcntl
import os
import subprocess
import sys
import threading
from pathlib import Path

import kt.kdtree  # noqa: F401 (installs the lock, as every kernel's first call does)
from kt import numba_cache


def test_saving_an_entry_waits_for_the_index_lock(tmp_path):
    from numba.core.caching import IndexDataCacheFile

    index = IndexDataCacheFile(str(tmp_path), "f-1.py311", ("stamp", 1))
    finished = threading.Event()
    saver = threading.Thread(target=lambda: (index.save("key", b"machine code"), finished.set()))
    with open(index._index_path + ".lock", "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # another process saving
        saver.start()
        assert not finished.wait(0.5)  # the save waits for it
    saver.join(10)
    assert finished.is_set() and index.load("key") == b"machine code"


def _copy_of_kt(tmp_path) -> Path:
    import shutil

    root = tmp_path / "pkg"
    shutil.copytree(Path(numba_cache.__file__).parent, root / "kt",
                    ignore=shutil.ignore_patterns("__pycache__"))
    return root


HITS = "import kt.kdtree as k; k._shuffled(5); print(sum(k._shuffled.stats.cache_hits.values()))"


def test_a_kernel_cached_from_other_sources_is_not_loaded(tmp_path):
    """A process started before an edit of another kt file saved its kernel after the edit, and
    every later process loaded that old code: numba checks a kernel's own file only, and kt's
    stamp file was checked at import alone (a review reproduced it)."""
    root = _copy_of_kt(tmp_path)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(root)

    def run(code):
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                              cwd=tmp_path, timeout=300)
        assert done.returncode == 0, done.stderr
        return done.stdout.split()

    early = subprocess.Popen([sys.executable, "-c", "import kt.kdtree as k; print('ready', flush=True); "
                              "input(); " + HITS], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True, env=env, cwd=tmp_path)
    try:
        assert early.stdout.readline().strip() == "ready"  # it imported the sources before the edit
        early_digest = run("import kt.numba_cache as c; print(c.sources_digest())")
        robots = root / "kt" / "robots.py"
        robots.write_text(robots.read_text() + "\n# an edit of another file than kdtree.py\n")
        run("import kt.kdtree")  # a process of the edited sources starts
        out, _ = early.communicate("go\n", timeout=300)  # the early one compiles and saves
    finally:
        early.kill()
    assert early.returncode == 0 and out.split() == ["0"]
    assert run(HITS) == ["0"]  # the early process's entry is not loaded: compiled anew
    assert run(HITS) == ["1"]  # and this one is, by a process of the same sources
    assert run("import kt.numba_cache as c; print(c.sources_digest())") != early_digest
    # An edit of a file no kernel is compiled from keeps the kernels (results.json's digest changes).
    digests = "import kt.numba_cache as c; print(c.sources_digest(), c.kernels_digest())"
    before = run(digests)
    transfer = root / "kt" / "transfer.py"
    transfer.write_text(transfer.read_text() + "\n# an edit of a file without kernels\n")
    after = run(digests)
    assert after[0] != before[0] and after[1] == before[1]
    assert run(HITS) == ["1"]


def test_the_kernel_sources_are_the_files_importing_numba_and_the_kt_modules_they_import():
    texts = {"a": "from numba import njit\nfrom kt import (b,\n    c as cc)\nimport kt.d\n",
             "b": "from kt.e import x\n", "c": "", "d": "", "e": "def f():\n    from kt import f\n",
             "f": "", "g": "from kt import a\n"}
    assert numba_cache.kernel_sources(texts) == ["a", "b", "c", "d", "e"]  # f: inside a function
    mine = numba_cache.kernel_sources()
    assert {"kdtree", "explore", "models", "evaluate", "robots", "threads"} <= set(mine)
    assert not {"transfer", "config", "cli", "experiment", "report", "plot"} & set(mine)


def test_every_kernel_of_kt_is_stamped_with_the_kernels_digest():
    """A kernel made before the stamp was installed (kt.robots is imported before kt.kdtree)
    would be checked against its own file alone."""
    import importlib

    from numba.core.registry import CPUDispatcher

    kernels = [value for name in ("robots", "kdtree", "models", "evaluate", "explore")
               for value in vars(importlib.import_module(f"kt.{name}")).values()
               if isinstance(value, CPUDispatcher) and value.__module__ == f"kt.{name}"]
    assert len(kernels) > 20 and {k.__module__ for k in kernels} >= {"kt.robots", "kt.explore"}
    for kernel in kernels:
        stamp = kernel._cache._cache_file._source_stamp
        assert isinstance(stamp, tuple) and stamp[1] == numba_cache.kernels_digest(), kernel
    # kt.config imports kt.robots before any kernel module: its kernel must be stamped too.
    code = ("import kt.robots as r; s = r.planar_forward_one._cache._cache_file._source_stamp; "
            "print(isinstance(s, tuple))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.split() == ["True"], done.stderr


def test_a_file_system_without_locks_still_caches(tmp_path, monkeypatch):
    from numba.core.caching import IndexDataCacheFile

    def no_locks(handle, mode):
        raise OSError(37, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_locks)
    index = IndexDataCacheFile(str(tmp_path), "f-1.py311", ("stamp", 1))
    index.save("key", b"machine code")
    assert index.load("key") == b"machine code"
