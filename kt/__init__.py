"""kt: knowledge transfer for learning robot kinematics (Makondo & Rosman, 2019)."""

import hashlib
from pathlib import Path

__version__ = "0.1.0"


def _drop_stale_numba_cache() -> None:
    """Delete numba's cached machine code when any kt source changed.

    numba keys each cached function on its own file only, but a kernel compiled in explore.py
    carries the code of the kdtree.py functions it calls: after an edit of kdtree.py alone,
    explore.py's cache would keep running the old tree. A hash of every kt source guards that.
    """
    here = Path(__file__).parent
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(here.glob("*.py")))).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "numba-sources.sha256"
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass  # no stamp yet: treat every cached kernel as stale
    try:
        for stale in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            stale.unlink(missing_ok=True)
        # Python may not have made the folder (PYTHONDONTWRITEBYTECODE): without the stamp the
        # next start would delete the kernels this one is about to compile.
        cache.mkdir(exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass  # a read-only install: numba then does not cache there either


_drop_stale_numba_cache()
