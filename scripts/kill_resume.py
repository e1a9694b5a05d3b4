"""The measurements of issue 5 on one 40-job sweep (two-link, LPA at 4 transfer times x 10 seeds):

1. wall time on the basic launcher vs joblib with --jobs workers, and their ratio;
2. the same sweep on joblib killed halfway with SIGKILL to its whole process group, then started
   again with the same command: it completes, the jobs finished before the kill are not rerun
   (their results.csv/results.json keep their bytes and mtimes), no results.csv is ever truncated,
   and every job's results.csv is byte-identical to the uninterrupted basic sweep's.

    .venv/bin/python scripts/kill_resume.py [--out DIR] [--jobs 2] [--kill-at 20]
        [--repeat N] [--ratio-only] [-- EXTRA OVERRIDES, e.g. robot=three_link schedule=three_link]

On a shared machine other processes slow single runs down: --repeat N alternates the two
launchers N times and compares the fastest run of each (the usual estimate of the undisturbed
time), printing every run.

Exits non-zero if any check fails.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SWEEP = ["seed=range(10)", "transfer=lpa", "schedule.transfer_at=60,120,180,240"]
TOTAL = 40


def kt_run() -> str:
    beside = Path(sys.executable).with_name("kt-run")
    return str(beside) if beside.exists() else (shutil.which("kt-run") or "kt-run")


def environment() -> dict:
    env = dict(os.environ, KT_NO_PROGRESS="1")
    env.pop("KT_JOBS", None)
    return env


EXTRA: list = []


def command(sweep_dir: Path, *launcher: str) -> list:
    return [kt_run(), "-m", *SWEEP, *EXTRA, *launcher, f"hydra.sweep.dir={sweep_dir}"]


def run(sweep_dir: Path, *launcher: str) -> tuple[float, str]:
    started = time.perf_counter()
    done = subprocess.run(command(sweep_dir, *launcher), env=environment(), capture_output=True,
                          text=True)
    seconds = time.perf_counter() - started
    output = done.stdout + done.stderr
    (sweep_dir.parent / f"{sweep_dir.name}.log").write_text(output)
    if done.returncode != 0:
        sys.exit(f"kt-run failed ({done.returncode}); see {sweep_dir.parent / sweep_dir.name}.log\n"
                 + output[-3000:])
    return seconds, output


def alive_in_group(pgid: int) -> list:
    """Processes of the group that still run (zombies waiting to be reaped do not count)."""
    alive = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            alive.append(int(stat.parent.name))
    return alive


def finished(sweep_dir: Path) -> list:
    """Job directories whose results.json is in place (written after results.csv)."""
    return sorted(p.parent.name for p in sweep_dir.glob("*/results.json"))


def snapshot(sweep_dir: Path, names) -> dict:
    out = {}
    for name in names:
        for file in ("results.csv", "results.json"):
            path = sweep_dir / name / file
            out[(name, file)] = (path.stat().st_mtime_ns, hashlib.sha256(path.read_bytes()).hexdigest())
    return out


def csv_bytes(sweep_dir: Path) -> dict:
    return {p.parent.name: p.read_bytes() for p in sweep_dir.glob("*/results.csv")}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="work folder (default: a temp folder)")
    parser.add_argument("--jobs", type=int, default=2, help="joblib workers (default 2)")
    parser.add_argument("--kill-at", type=int, default=TOTAL // 2,
                        help="kill once this many jobs are done (default 20)")
    parser.add_argument("--ratio-only", action="store_true", help="measure the ratio, skip the kill")
    parser.add_argument("--repeat", type=int, default=1, help="time each launcher N times (default 1)")
    parser.add_argument("extra", nargs="*", help="more overrides for every sweep (after --)")
    args = parser.parse_args()
    EXTRA[:] = args.extra
    out = args.out or Path(tempfile.mkdtemp(prefix="kt-kill-resume-"))
    out.mkdir(parents=True, exist_ok=True)
    for name in ("basic", "joblib", "killed"):
        shutil.rmtree(out / name, ignore_errors=True)
    joblib = ["hydra/launcher=joblib", f"hydra.launcher.n_jobs={args.jobs}"]
    failures = []

    def check(ok: bool, what: str) -> None:
        print(f"  [{'ok' if ok else 'FAIL'}] {what}")
        if not ok:
            failures.append(what)

    print(f"kt-run -m {' '.join(SWEEP + EXTRA)}   ({TOTAL} jobs, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.1f}; work folder {out})")
    times = {"basic": [], "joblib": []}
    for repeat in range(args.repeat):
        for name, launcher in (("basic", ()), ("joblib", joblib)):
            if repeat:
                shutil.rmtree(out / name)
            seconds, _ = run(out / name, *launcher)
            times[name].append(seconds)
            label = "basic launcher:" if name == "basic" else f"joblib, n_jobs={args.jobs}:"
            print(f"{label:26s} {seconds:7.1f} s   (load average then {os.getloadavg()[0]:.1f})")
    basic_s, joblib_s = min(times["basic"]), min(times["joblib"])
    if args.repeat > 1:
        print(f"fastest of {args.repeat}: basic {basic_s:.1f} s, joblib {joblib_s:.1f} s")
    print(f"speed-up basic/joblib:     {basic_s / joblib_s:7.2f}x")
    reference = csv_bytes(out / "basic")
    check(len(reference) == TOTAL, f"basic sweep wrote {len(reference)}/{TOTAL} results.csv")
    check(csv_bytes(out / "joblib") == reference, "joblib results are byte-identical to basic's")
    if args.ratio_only:
        return 1 if failures else 0

    print(f"\nkill -9 of the process group of a joblib sweep once {args.kill_at} jobs are done")
    killed = out / "killed"
    process = subprocess.Popen(command(killed, *joblib), env=environment(),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
    started = time.perf_counter()
    while len(finished(killed)) < args.kill_at and process.poll() is None:
        time.sleep(0.02)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    time.sleep(0.5)
    survivors = alive_in_group(process.pid)
    before = finished(killed)
    print(f"  killed after {time.perf_counter() - started:.1f} s with {len(before)}/{TOTAL} jobs done")
    check(not survivors, f"no process of the killed group survived {survivors or ''}")
    check(args.kill_at <= len(before) < TOTAL, "the kill came mid-sweep")

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from kt.results import ResultsError, read_results

    truncated = []
    for path in killed.glob("*/results.csv"):
        try:
            read_results(path)
        except ResultsError as error:
            truncated.append(str(error))
    temp_files = list(killed.glob("*/.results.*.tmp"))
    check(not truncated, f"no truncated results.csv after the kill ({len(list(killed.glob('*/results.csv')))} present)")
    print(f"  stray temporary files left by the kill: {len(temp_files)} "
          "(named .results.csv-*.tmp; kt-plot and resume ignore them)")
    kept = snapshot(killed, before)

    resume_s, output = run(killed, *joblib)
    skipped = output.count("already complete, skipped")
    print(f"  resumed with the same command: {resume_s:.1f} s, {skipped} jobs skipped, "
          f"{TOTAL - skipped} run")
    check(skipped == len(before), "exactly the jobs finished before the kill were skipped")
    check(snapshot(killed, before) == kept,
          "their results.csv and results.json are untouched (same bytes and mtimes)")
    check(len(finished(killed)) == TOTAL, f"the resumed sweep completed all {TOTAL} jobs")
    check(csv_bytes(killed) == reference,
          "every job's results.csv is byte-identical to the uninterrupted basic sweep's")
    print(f"\n{'all checks passed' if not failures else f'{len(failures)} check(s) FAILED'}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
