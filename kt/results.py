"""The only reader and writer of ``results.csv`` (schema: INTERFACE.md).

One row per evaluation. Writes are atomic: the rows go to a temporary file in the same
directory, which is then renamed over ``results.csv``, so an interrupted run never leaves a
truncated file. Beside it, ``results.json`` records the hash of the resolved config that produced
the rows (and the run's wall time); it is renamed into place after the CSV, so a CSV whose
``results.json`` names the same config is complete for that config (resume relies on this).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import multiprocessing
import os
import sys
import tempfile
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS_NAME = "results.csv"
META_NAME = "results.json"

COLUMNS = (
    "label",
    "robot",
    "transfer",
    "transfer_at",
    "threshold",
    "seed",
    "time",
    "reaching_rate",
    "mean_error",
    "n_own",
    "n_transferred",
    "transfer_accuracy",
    "reuse_fraction",
    "experiment",
    "reaching_rate_before_transfer",
    "mean_error_before_transfer",
)
# Columns a results.csv of an older kt lacks: read as empty. On the row at the transfer time they
# hold the same evaluation of the model just before the transfer (the curve's instant step).
ADDED_COLUMNS = ("reaching_rate_before_transfer", "mean_error_before_transfer")

# pandas' default missing-value words (read_csv's na_values), for the number columns.
_NA_WORDS = ["", "#N/A", "#N/A N/A", "#NA", "-1.#IND", "-1.#QNAN", "-NaN", "-nan", "1.#IND", "1.#QNAN",
             "<NA>", "N/A", "NA", "NULL", "NaN", "None", "n/a", "nan", "null"]

NUMERIC_COLUMNS = (
    "transfer_at",
    "threshold",
    "seed",
    "time",
    "reaching_rate",
    "mean_error",
    "n_own",
    "n_transferred",
    "transfer_accuracy",
    "reuse_fraction",
    "reaching_rate_before_transfer",
    "mean_error_before_transfer",
)
_TEXT_TYPES = {"label": str, "robot": str, "transfer": str, "experiment": str}
_NA_VALUES = {column: ([""] if column not in NUMERIC_COLUMNS else _NA_WORDS) for column in COLUMNS}

# What kt-run can write in each numeric column: a value outside is an edited or foreign file.
_RANGES = (
    ("seed", 0, math.inf), ("time", 0, math.inf), ("transfer_at", 0, math.inf),
    ("threshold", 0, math.inf), ("reaching_rate", 0, 1), ("mean_error", 0, math.inf),
    ("n_own", 0, math.inf), ("n_transferred", 0, math.inf), ("transfer_accuracy", 0, 1),
    ("reuse_fraction", 0, 1), ("reaching_rate_before_transfer", 0, 1),
    ("mean_error_before_transfer", 0, math.inf),
)


class ResultsError(ValueError):
    """A results file is missing, truncated or does not follow the schema."""


def _format(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        return repr(value)
    return str(value)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it and a rename: a reader (or a
    crash) sees the old file or the new one, never part of it, and no temporary file is left."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it private; results are for sharing
        with os.fdopen(fd, "w", newline="") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def results_text(rows) -> str:
    """The text of a results.csv holding ``rows`` (dicts with the schema's columns; the
    ``ADDED_COLUMNS`` may be left out, as empty)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        missing = set(COLUMNS) - set(row) - set(ADDED_COLUMNS)
        if missing:
            raise ResultsError(f"a results row lacks the columns {sorted(missing)}")
        writer.writerow([_format(row.get(c)) for c in COLUMNS])
    return buffer.getvalue()


def same_cells(old: bytes, new: bytes) -> tuple[bool, list[str]]:
    """Whether results.csv text ``new`` holds every column of ``old`` with the same text in every
    cell, row for row; and the columns ``new`` adds (a file of an older kt against this kt's
    rewrite of it: the same rows, two columns more)."""
    old_rows, new_rows = (list(csv.reader(io.StringIO(data.decode(errors="replace"), newline="")))
                          for data in (old, new))
    if not old_rows or not new_rows or len(old_rows) != len(new_rows):
        return False, []
    header = new_rows[0]
    added = [column for column in header if column not in old_rows[0]]
    if any(column not in header for column in old_rows[0]):
        return False, added
    where = [header.index(column) for column in old_rows[0]]
    same = all(len(b) == len(header) and [b[i] for i in where] == a
               for a, b in zip(old_rows[1:], new_rows[1:]))
    return same, added


def write_results(directory, rows, config_hash: str = "", meta: dict | None = None) -> Path:
    """Write ``rows`` (dicts with the schema's columns) atomically to ``directory/results.csv``."""
    return write_results_text(directory, results_text(rows), len(rows), config_hash, meta)


def write_results_text(directory, text: str, n_rows: int, config_hash: str = "",
                       meta: dict | None = None) -> Path:
    """``write_results`` for the text of ``n_rows`` rows made already (``results_text``)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / RESULTS_NAME
    atomic_write_text(path, text)
    record = {"config_hash": config_hash, "rows": n_rows, "sha256": _sha256(text.encode()), **(meta or {})}
    atomic_write_text(directory / META_NAME, json.dumps(record, indent=2, sort_keys=True) + "\n")
    return path


def read_record(directory) -> dict:
    """The ``results.json`` kt-run wrote in ``directory``; {} if there is none or it is unreadable."""
    try:
        record = json.loads((Path(directory) / META_NAME).read_text())
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def completed_config_hash(directory) -> str | None:
    """The config hash recorded beside a finished ``results.csv``, or None if there is none."""
    directory = Path(directory)
    if not (directory / RESULTS_NAME).is_file():
        return None
    value = read_record(directory).get("config_hash")
    return value if isinstance(value, str) else None


def read_results(path) -> pd.DataFrame:
    """Read one results file; raise ``ResultsError`` naming the file when it is unusable."""
    path = Path(path)
    if not path.is_file():
        raise ResultsError(f"{path}: no such results file")
    try:
        data = path.read_bytes()  # read once: parsed here, checked whole in _check_whole
    except OSError as error:  # no read permission, say
        raise ResultsError(f"{path}: cannot be read ({error.strerror})") from None
    record = read_record(path.parent)
    if not record and (path.parent / META_NAME).exists():  # else the checks below are off
        raise ResultsError(f"{path}: the {META_NAME} beside it is not the record kt-run writes "
                           "(not valid JSON, or not an object), so the file cannot be checked "
                           "against it; move both files away to run the job again")
    try:
        # In the text columns only an empty cell is missing: a run labelled NA, nan or None keeps
        # its label (pandas reads those words as missing by default, and the file then looked
        # damaged). The number columns keep pandas' missing-value words (a hand-made 'nan').
        # low_memory=False: each column's type from all its rows, not chunk by chunk (a long
        # file's hand-made word far down gave a DtypeWarning, which kt-plot took for a skip).
        frame = pd.read_csv(io.BytesIO(data), dtype=_TEXT_TYPES, keep_default_na=False,
                            na_values=_NA_VALUES, low_memory=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as error:
        raise ResultsError(f"{path}: not a readable CSV ({error})") from None
    for column in ADDED_COLUMNS:
        if column not in frame.columns:
            frame[column] = math.nan
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise ResultsError(f"{path}: missing columns {missing}")
    if frame.empty:
        raise ResultsError(f"{path}: holds no rows")
    _check_whole(path, len(frame), data, record)
    for column in NUMERIC_COLUMNS:
        if frame[column].dtype.kind in "fiu":  # parsed as numbers already (kt-run's files)
            continue
        converted = pd.to_numeric(frame[column], errors="coerce")
        if (converted.isna() & frame[column].notna()).any():
            raise ResultsError(f"{path}: column {column!r} holds values that are not numbers")
        frame[column] = converted
    # one array for the range checks: a pandas call per column was most of the cost of reading a file
    columns, low, high = zip(*_RANGES)
    values = frame[list(columns)].to_numpy(dtype=float, na_value=math.nan)
    outside = (values < low) | (values > high)  # nan compares false: kept
    if outside.any():
        first = int(np.flatnonzero(outside.any(axis=0))[0])  # the first column of _RANGES
        column, low, high = _RANGES[first]
        allowed = f"[{low:g}, {high:g}]" if high < math.inf else f">= {low:g}"
        value = frame[column].iloc[int(np.flatnonzero(outside[:, first])[0])]
        raise ResultsError(f"{path}: column {column!r} holds {value:g}, outside {allowed} "
                           "(kt-run never writes that: an edited file?)")
    required = ["label", "seed", "time", "reaching_rate", "mean_error"]
    gaps = np.column_stack([frame["label"].isna().to_numpy()]
                           + [np.isnan(values[:, columns.index(c)]) for c in required[1:]])
    incomplete = gaps.any(axis=1)
    if incomplete.any():
        lacking = [c for c, gap in zip(required, gaps.T) if gap.any()]
        raise ResultsError(
            f"{path}: {int(incomplete.sum())} row(s) lack a value of {', '.join(lacking)} "
            "(truncated or edited file)"
        )
    seeds = frame["seed"]
    # kt-run's seeds: whole numbers, 0 <= seed < 2**63 (an int64 column holds no more; as floats,
    # 2**63 - 1 would round up to 2**63)
    if seeds.dtype.kind == "i":  # int64 (uint64 for 2**63 and above): exact ints
        odd = seeds.to_numpy() < 0
    elif seeds.dtype.kind == "u":
        odd = seeds.to_numpy() >= np.uint64(2**63)
    else:
        odd = ((seeds % 1 != 0) | (seeds < 0) | (seeds >= 2.0**63)).to_numpy()
    if odd.any():
        bad = seeds.iloc[np.flatnonzero(odd)[0]]
        raise ResultsError(f"{path}: column 'seed' holds {bad:g}, not a whole number kt-run could "
                           "have seeded a run with (an edited file?)")
    runs = frame[["experiment", "robot", "label"]].to_numpy(dtype=object)
    if (runs == runs[0]).all():  # one run's rows (kt-run's files): only seed and time can repeat
        repeats = len(frame) - len(set(zip(seeds.tolist(), frame["time"].tolist())))
    else:
        repeats = int(frame.duplicated(["experiment", "robot", "label", "seed", "time"]).sum())
    if repeats:
        raise ResultsError(f"{path}: {repeats} row(s) repeat the label, seed and time of "
                           "another row (kt-run writes one row per evaluation: an edited file?)")
    frame["source_file"] = str(path)
    frame["settings"] = _recorded_settings(record)
    written_by = record.get("kt") if isinstance(record.get("kt"), dict) else {}
    frame["kt_sources"] = str(written_by.get("sources") or "")  # "" before kt recorded it
    classes = written_by.get("classes") if isinstance(written_by.get("classes"), dict) else {}
    frame["kt_classes"] = json.dumps(classes, sort_keys=True, default=str) if classes else ""
    return frame


def _recorded_settings(record: dict) -> str:
    """The run's settings kt-run recorded in the results.json beside a file (``Settings.science``),
    as sorted JSON; "" when there are none (a file kt-run did not write, or an older kt)."""
    settings = record.get("settings")
    return json.dumps(settings, sort_keys=True) if isinstance(settings, dict) else ""


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _check_whole(path: Path, n_rows: int, data: bytes, record: dict) -> None:
    """A file cut short (a copy or a disk that stopped mid-write) parses as a shorter table, its
    last row padded with empty cells: refuse rows with fewer fields than the header, and a row
    count other than the one ``results.json`` beside the file recorded when kt wrote it. Its
    checksum there catches the rest: a file cut inside its last field (``custom`` read ``cus``,
    a made-up experiment) and hand edits that stay in range; where an older kt recorded none, a
    file of kt's without its final newline is cut short. ``data``: the file's bytes; ``record``:
    its results.json ({} for none)."""
    lengths = [len(row) for row in csv.reader(io.StringIO(data.decode(), newline="")) if row]
    short = [i for i, length in enumerate(lengths[1:], start=2) if length != lengths[0]]
    if short:
        raise ResultsError(f"{path}: line {short[0]} has {lengths[short[0] - 1]} fields, the header "
                           f"{lengths[0]} (truncated or edited file)")
    expected = record.get("rows")  # none: not written by kt-run, or its record is gone
    if isinstance(expected, int) and expected != n_rows:
        raise ResultsError(f"{path}: holds {n_rows} rows but {META_NAME} beside it records "
                           f"{expected} (truncated or edited file)")
    checksum = record.get("sha256")
    data = data.replace(b"\r\n", b"\n")  # kt writes \n; a copy may have made \r\n
    if isinstance(checksum, str) and checksum != _sha256(data):
        raise ResultsError(f"{path}: its bytes differ from the checksum {META_NAME} beside it "
                           "recorded when kt-run wrote it (truncated or edited file)")
    if isinstance(expected, int) and not data.endswith(b"\n"):
        raise ResultsError(f"{path}: its last line has no end (truncated file)")


def _walk(directory: Path) -> list[Path]:
    """Every ``results.csv`` under ``directory``, through symlinked folders too (a folder of links
    to the sweeps one compares; rglob does not follow them), each real folder once."""
    found, seen = [], set()
    def unreadable(error: OSError) -> None:  # os.walk would pass over it in silence
        warnings.warn(f"skipping {error.filename}: cannot read the folder ({error.strerror})", stacklevel=3)

    for root, folders, names in os.walk(directory, onerror=unreadable, followlinks=True):
        real = os.path.realpath(root)
        if real in seen:  # a link back up the tree, or two links to one folder
            folders[:] = []
            continue
        seen.add(real)
        folders.sort()
        if RESULTS_NAME in names:
            found.append(Path(root) / RESULTS_NAME)
    return found


def find_results(directories) -> list[Path]:
    """Every ``results.csv`` under the given directories (or files; one path alone too), sorted."""
    if isinstance(directories, (str, os.PathLike)):
        directories = [directories]
    found = []
    for directory in directories:
        directory = Path(directory)
        if directory.is_file():
            if directory.suffix.lower() != ".csv":  # results.json beside it, a figure, ...
                raise ResultsError(f"{directory}: not a results CSV (give a {RESULTS_NAME} or a "
                                   "folder holding some)")
            found.append(directory)
        elif directory.is_dir():
            found.extend(_walk(directory))
        else:
            raise ResultsError(f"{directory}: no such directory")
    unique = {}  # one file given twice (sw1 and sw1/../sw1) is one file, read once
    for path in found:
        unique.setdefault(path.resolve(), path)
    return sorted(unique.values())


PARALLEL_FROM = 200  # files: below it, starting worker processes costs about what they save
SHARE_FROM = 20  # files a worker is given at least at once (each share comes back as one frame)


def load_all(directories, workers: int = 1) -> pd.DataFrame:
    """Concatenate every readable results file under ``directories``.

    Unusable files are skipped with a warning naming each one; no usable file at all is an error.
    ``workers`` > 1 reads ``PARALLEL_FROM`` files or more in that many processes (kt-plot uses
    the CPUs it may; ``python scripts/plot_scale.py`` measures it), rows and warnings in the
    same order as in one.
    """
    if isinstance(directories, (str, os.PathLike)):
        directories = [directories]
    paths = find_results(directories)
    if not paths:
        raise ResultsError(f"no {RESULTS_NAME} found under {', '.join(map(str, directories))}")
    if workers < 2 or len(paths) < PARALLEL_FROM:
        parts = [_read_files(paths)]
    else:  # a few shares per worker: a frame per file to send back cost more than the reading
        size = max(SHARE_FROM, math.ceil(len(paths) / (4 * workers)))
        shares = [paths[i:i + size] for i in range(0, len(paths), size)]
        # fork where it is safe and cheap (Linux: no re-import); spawn elsewhere
        context = multiprocessing.get_context("fork" if sys.platform == "linux" else "spawn")
        with ProcessPoolExecutor(min(workers, len(shares)), mp_context=context) as pool:
            parts = list(pool.map(_read_files, shares))
    for _, skipped in parts:
        for message in skipped:
            warnings.warn(f"skipping {message}", stacklevel=2)
    frames = [frame for frame, _ in parts if frame is not None]
    if not frames:
        raise ResultsError("none of the results files found is usable (see the warnings above)")
    return pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]


def _read_files(paths) -> tuple[pd.DataFrame | None, list[str]]:
    """The rows of the usable files of ``paths`` (None if none is) and, in order, why each of
    the others is unusable."""
    frames, skipped = [], []
    for path in paths:
        try:
            frames.append(read_results(path))
        except ResultsError as error:
            skipped.append(str(error))
    return (pd.concat(frames, ignore_index=True) if frames else None), skipped
