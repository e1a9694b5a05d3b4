"""kt/numba_cache.py: numba's cache index is locked while saved and loaded, and stale kernels
are dropped wherever numba keeps kt's."""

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


def test_stale_kernels_are_dropped_and_current_ones_kept(tmp_path):
    kernel, index = tmp_path / "kdtree.insert-1.py311.1.nbc", tmp_path / "kdtree.insert-1.py311.nbi"
    for path in (kernel, index):
        path.write_bytes(b"x")
    numba_cache.drop_stale(tmp_path, "digest")  # no stamp yet: stale
    assert not kernel.exists() and not index.exists()
    assert (tmp_path / numba_cache.STAMP).read_text() == "digest"
    kernel.write_bytes(b"x")
    numba_cache.drop_stale(tmp_path, "digest")
    assert kernel.exists()  # compiled from the same sources
    numba_cache.drop_stale(tmp_path, "other")
    assert not kernel.exists()


def test_the_folder_under_numba_cache_dir_is_the_one_numba_uses(tmp_path):
    code = ("import kt.numba_cache as c, kt.kdtree as k; "
            "print(c.cache_dirs()[-1]); print(k.insert._cache._cache_path)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path)))
    ours, numbas = done.stdout.split()
    assert ours == numbas and Path(ours).parent == tmp_path, done.stderr
    assert (Path(ours) / numba_cache.STAMP).exists()  # import kt checked it for stale kernels


def test_a_file_system_without_locks_still_caches(tmp_path, monkeypatch):
    from numba.core.caching import IndexDataCacheFile

    def no_locks(handle, mode):
        raise OSError(37, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_locks)
    index = IndexDataCacheFile(str(tmp_path), "f-1.py311", ("stamp", 1))
    index.save("key", b"machine code")
    assert index.load("key") == b"machine code"
