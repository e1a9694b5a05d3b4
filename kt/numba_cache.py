"""numba's on-disk cache of kt's kernels, made safe for kt's use: ``import kt`` takes a hash of all
of kt's sources (``prepare``), and every module of kt's with kernels (kt/robots.py, kt/kdtree.py,
and those importing them) calls ``lock_index`` before it makes them, which stamps their cache
entries with that hash and locks numba's index (kt-plot, which compiles nothing, does not import
numba).

Two gaps, both in numba's cache as of 0.68:

- Staleness across files. numba stamps each cached function's index with a hash of its own file
  only, but a kernel compiled in explore.py carries the code of the kdtree.py functions it calls:
  after an edit of kdtree.py alone, explore.py's cache would keep running the old tree. kt adds
  the hash of every kt source, as this process imported them, to the stamp of each kernel of
  kt's, so numba treats an entry written from other sources as absent, in whichever folder it
  keeps the cache (``kt/__pycache__``, ``NUMBA_CACHE_DIR``, or ``~/.cache/numba`` when kt's
  folder is read-only), and also when a process started before an edit saves one after it.
- Processes saving at once. numba keeps one index per function (``<name>.nbi``: each compiled
  signature and the file of its machine code) and saves a signature by reading the index, adding
  the entry and writing it back. Two processes that compile different signatures of one function
  together (the workers of a sweep on a fresh install, one running without forgetting and one
  with it) can lose an entry, or leave one signature pointing at the other's machine code, which
  numba then loads without checking. kt holds an exclusive ``flock`` on ``<index>.lock`` while
  numba saves an entry and a shared one while it loads one.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

HERE = Path(__file__).parent


def _locked(method, mode: int):
    import fcntl

    def locked(self, *args, **kwargs):
        try:
            handle = open(self._index_path + ".lock", "a")
        except OSError:  # no cache folder yet (nothing to load) or a read-only one
            return method(self, *args, **kwargs)
        with handle:
            try:
                fcntl.flock(handle, mode)  # released when the file closes
            except OSError:  # a file system without locks (NFS mounted nolock): as numba alone
                pass
            return method(self, *args, **kwargs)

    locked.__wrapped__ = method
    return locked


def lock_index() -> bool:
    """Wrap numba's index save and load in a file lock, and stamp kt's entries with the digest of
    kt's sources (``stamp_with_sources``); False where that cannot be done. Every module of kt's
    with kernels calls it before it makes them (numba takes a kernel's stamp when it is made)."""
    stamp_with_sources()
    try:
        import fcntl

        from numba.core.caching import IndexDataCacheFile
    except ImportError:  # no fcntl (Windows) or another numba layout
        return False
    if getattr(IndexDataCacheFile, "_kt_locked", False):
        return True
    if not all(callable(getattr(IndexDataCacheFile, name, None)) for name in ("save", "load")):
        return False
    IndexDataCacheFile.save = _locked(IndexDataCacheFile.save, fcntl.LOCK_EX)
    IndexDataCacheFile.load = _locked(IndexDataCacheFile.load, fcntl.LOCK_SH)
    IndexDataCacheFile._kt_locked = True
    return True


@functools.lru_cache(maxsize=1)
def sources_digest() -> str:
    """sha256 of every kt source file: which code compiled the kernels (and, in results.json,
    which code wrote the results)."""
    return hashlib.sha256(b"".join(p.read_bytes() for p in sorted(HERE.glob("*.py")))).hexdigest()


def stamp_with_sources() -> bool:
    """Make the stamp numba keeps for each kernel of a kt file (a hash of that file) the pair of
    it and ``sources_digest()``, the digest of the sources this process imported; False where
    numba's layout is another."""
    try:
        from numba.core.caching import _SourceFileBackedLocatorMixin as Locator
    except ImportError:
        return False
    if not callable(getattr(Locator, "get_source_stamp", None)):
        return False
    if getattr(Locator.get_source_stamp, "_kt_stamped", False):
        return True
    original, digest, here = Locator.get_source_stamp, sources_digest(), HERE.resolve()

    def get_source_stamp(self):
        stamp = original(self)
        try:
            mine = Path(self._py_file).resolve().parent == here
        except (AttributeError, OSError, TypeError):
            mine = False
        return (stamp, digest) if mine else stamp

    get_source_stamp._kt_stamped = True
    get_source_stamp.__wrapped__ = original
    Locator.get_source_stamp = get_source_stamp
    return True


def prepare() -> None:
    """At ``import kt``: the digest of kt's sources as this process imported them (a later edit
    must not give the kernels of the old code the new digest)."""
    sources_digest()
