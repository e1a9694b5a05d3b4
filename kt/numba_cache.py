"""numba's on-disk cache of kt's kernels, made safe for kt's use: ``import kt`` takes a hash of the
sources kt's kernels are compiled from (``prepare``), and every module of kt's with kernels
(kt/robots.py, kt/kdtree.py, and those importing them) calls ``lock_index`` before it makes them,
which stamps their cache entries with that hash and locks numba's index (kt-plot, which compiles
nothing, does not import numba).

Two gaps, both in numba's cache as of 0.68:

- Staleness across files. numba stamps each cached function's index with a hash of its own file
  only, but a kernel compiled in explore.py carries the code of the kdtree.py functions it calls:
  after an edit of kdtree.py alone, explore.py's cache would keep running the old tree. kt adds
  the hash of the kernel sources (``kernel_sources``: every kt file that imports numba, and the
  kt modules those import), as this process imported them, to the stamp of each kernel of kt's,
  so numba treats an entry written from other sources as absent, in whichever folder it keeps
  the cache (``kt/__pycache__``, ``NUMBA_CACHE_DIR``, or ``~/.cache/numba`` when kt's folder is
  read-only), and also when a process started before an edit saves one after it. An edit of a
  file no kernel is compiled from (kt/transfer.py, kt/config.py, kt/cli.py, ...) keeps the cache:
  the next run does not spend a minute compiling.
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
import re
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
def _sources() -> dict[str, bytes]:
    """Every kt source file as this process first read it, by module name, in path order."""
    return {p.stem: p.read_bytes() for p in sorted(HERE.glob("*.py"))}


@functools.lru_cache(maxsize=1)
def sources_digest() -> str:
    """sha256 of every kt source file: which code wrote the results (results.json)."""
    return hashlib.sha256(b"".join(_sources().values())).hexdigest()


# Imports at the top level only: a kernel reads the globals of its module when it is compiled, and
# an import inside a function binds no global.
_USES_NUMBA = re.compile(r"^(?:import|from) numba\b", re.MULTILINE)
_KT_IMPORT = re.compile(r"^(?:from kt\.(\w+) import|import kt\.(\w+)"
                        r"|from kt import (?:\(([^)]*)\)|([\w, ]+)))", re.MULTILINE)


def kernel_sources(texts: dict[str, str] | None = None) -> list[str]:
    """The names of kt's modules a compiled kernel can depend on: each that imports numba, and
    every kt module one of those imports (a kernel is compiled with the kernels and constants it
    reads from them), transitively; imports at the top of a file only. ``texts`` maps module
    names to their sources (default: the files of kt/)."""
    if texts is None:
        texts = {name: text.decode("utf-8") for name, text in _sources().items()}
    todo = [name for name, text in texts.items() if _USES_NUMBA.search(text)]
    found = set()
    while todo:
        name = todo.pop()
        if name in found or name not in texts:
            continue
        found.add(name)
        for match in _KT_IMPORT.finditer(texts[name]):
            module, imported, in_brackets, listed = match.groups()
            names = in_brackets or listed
            todo.extend([module or imported] if names is None else
                        [n.strip().split(" as ")[0] for n in names.split(",") if n.strip()])
    return sorted(found)


@functools.lru_cache(maxsize=1)
def kernels_digest() -> str:
    """sha256 of the kernel sources (``kernel_sources``): which code compiled the kernels."""
    return hashlib.sha256(b"".join(_sources()[name] for name in kernel_sources())).hexdigest()


def stamp_with_sources() -> bool:
    """Make the stamp numba keeps for each kernel of a kt file (a hash of that file) the pair of
    it and ``kernels_digest()``, the digest of the kernel sources this process imported; False
    where numba's layout is another."""
    try:
        from numba.core.caching import _SourceFileBackedLocatorMixin as Locator
    except ImportError:
        return False
    if not callable(getattr(Locator, "get_source_stamp", None)):
        return False
    if getattr(Locator.get_source_stamp, "_kt_stamped", False):
        return True
    original, digest, here = Locator.get_source_stamp, kernels_digest(), HERE.resolve()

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
    """At ``import kt``: the digests of kt's sources as this process imported them (a later edit
    must not give the kernels or the results of the old code the new digest)."""
    sources_digest()
    kernels_digest()
