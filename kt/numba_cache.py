"""numba's on-disk cache of kt's kernels, made safe for kt's use: ``import kt`` drops stale kernels
(``prepare``) and ``kt.kdtree``, through which every kernel is called, locks the index
(``lock_index``; kt-plot, which compiles nothing, does not import numba).

Two gaps, both in numba's cache as of 0.68:

- Staleness across files. numba keys each cached function on its own file only, but a kernel
  compiled in explore.py carries the code of the kdtree.py functions it calls: after an edit of
  kdtree.py alone, explore.py's cache would keep running the old tree. A hash of every kt source,
  kept beside the cache, drops every cached kernel when any source changed.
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
import os
from pathlib import Path

HERE = Path(__file__).parent
STAMP = "numba-sources.sha256"


def cache_dirs() -> list[Path]:
    """Where numba may keep kt's kernels: ``kt/__pycache__``, and the folder for kt inside
    ``NUMBA_CACHE_DIR`` when that is set (numba then uses it instead)."""
    dirs = [HERE / "__pycache__"]
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        try:
            from numba.core.caching import UserProvidedCacheLocator

            dirs.append(Path(root) / UserProvidedCacheLocator.get_suitable_cache_subpath(str(HERE / "kdtree.py")))
        except (ImportError, AttributeError):
            pass  # another numba: its own staleness rules only
    return dirs


def drop_stale(folder: Path, digest: str) -> None:
    """Delete the cached kernels in ``folder`` unless its stamp is ``digest``; then stamp it."""
    stamp = folder / STAMP
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass  # no stamp yet: treat every cached kernel as stale
    try:
        for stale in list(folder.glob("*.nbi")) + list(folder.glob("*.nbc")):
            stale.unlink(missing_ok=True)
        # Python may not have made the folder (PYTHONDONTWRITEBYTECODE): without the stamp the
        # next start would delete the kernels this one is about to compile.
        folder.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass  # a read-only install: numba then does not cache there either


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
    """Wrap numba's index save and load in a file lock; False where that cannot be done."""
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


def prepare() -> None:
    digest = sources_digest()
    for folder in cache_dirs():
        drop_stale(folder, digest)
