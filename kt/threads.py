"""Rows of independent work split over threads: compiled kernels that release the GIL
(``nogil=True``) run side by side on the CPUs this process may use.

Plain threads, started per call, not a pool: a pool's threads do not exist in a child process
that forks later, and work handed to them there would wait forever.
"""

from __future__ import annotations

import os
import threading

MIN_ROWS = 4096  # rows below which one thread beats handing rows out (start-up is ~0.1 ms)
MAX_THREADS = 8  # by default, at most this many
MAX_CHOSEN = 256  # KT_THREADS at most: 20000 made each large evaluation start 20000 threads


def usable_cores() -> int:
    """The cores this process may run on (a container's or a SLURM allocation's, not the host's)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def cpus() -> int:
    """Threads to use: ``KT_THREADS`` if set (``KT_THREADS=1``: one thread, e.g. for a sweep that
    already runs a job per CPU), else the CPUs this process may run on, at most ``MAX_THREADS``."""
    chosen = os.environ.get("KT_THREADS", "").strip()
    if chosen:
        # "-2", "many", "0" and "²" (a digit to str.isdigit, not to int) are all refused
        count = int(chosen) if chosen.isascii() and chosen.isdigit() else 0
        if not 1 <= count <= MAX_CHOSEN:
            raise ValueError(f"KT_THREADS={chosen!r} is not allowed: give a whole number of "
                             f"threads from 1 to {MAX_CHOSEN}")
        return count
    return max(1, min(usable_cores(), MAX_THREADS))


def threads_problem() -> str | None:
    """The sentence a ``KT_THREADS`` that cannot be used gets, None if it can (checked before a
    run: only evaluations of thousands of test points read it)."""
    try:
        cpus()
    except ValueError as error:
        return str(error)
    return None


def split_rows(work, n: int, threads: int | None = None, minimum: int = MIN_ROWS) -> None:
    """``work(start, stop)`` for contiguous ranges covering ``0..n-1``, one per thread (the
    calling thread takes the first). ``work`` must write only its own rows. An error in any
    range is raised here, after every thread has finished."""
    if n < minimum:  # first: a run's incremental evaluations come here with a few rows
        work(0, n)
        return
    threads = cpus() if threads is None else max(1, int(threads))
    if threads < 2:
        work(0, n)
        return
    cuts = [n * t // threads for t in range(threads + 1)]
    errors = []

    def run(start, stop):
        try:
            work(start, stop)
        except BaseException as error:
            errors.append(error)

    helpers = [threading.Thread(target=run, args=(cuts[t], cuts[t + 1])) for t in range(1, threads)]
    for helper in helpers:
        helper.start()
    run(cuts[0], cuts[1])
    for helper in helpers:
        helper.join()
    if errors:
        raise errors[0]
