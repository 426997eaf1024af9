"""The bench's CSV and its invariants.

The schema and its older versions, checking, repairing and appending rows under a lock, the environment sidecar, and
which rows a run must recompute.

Part of ``jdr bench`` (:mod:`benchmark.bench`, whose docstring states the invariants).
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

from jdr.environment import ENV_FORMAT
from jdr.errors import JdrInputError
from jdr.files import atomic_path, os_reason

#: The CSV schema, in order. ``params`` is JSON; ``status`` is ``ok`` or ``failed``.
COLUMNS_V1 = ["dataset", "dataset_id", "scene", "frame", "sigma", "method", "map_kind", "seed", "pattern", "status",
              "psnr", "ssim", "seconds", "height", "width", "params", "jdr_version", "git_rev", "error"]
#: Schema 2 adds ``env_id``: the :func:`jdr.environment.environment_id` of the packages that
#: computed the row, spelled out in the sidecar ``NAME.env.json``. Schema-1 files (jdr 0.1.0)
#: still read, their rows without environment (``env_id`` empty).
COLUMNS_V2 = COLUMNS_V1 + ["env_id"]
#: Schema 3 adds the mean CIEDE2000 colour error and the PSNR of the centre, middle and
#: periphery rings of the valid mask (:mod:`jdr.metrics`); older rows leave them empty.
METRIC_COLUMNS = ["ciede2000", "psnr_centre", "psnr_middle", "psnr_periphery"]
COLUMNS_V3 = COLUMNS_V2 + METRIC_COLUMNS
#: Schema 4 adds the protocol (``srgb``: the thesis's, Gaussian noise on the 8-bit image; ``raw``:
#: Poisson-Gaussian noise on the linear raw mosaic) and the raw noise profile. Rows of older schemas
#: read as protocol ``srgb``.
COLUMNS = COLUMNS_V3 + ["protocol", "noise"]
PROTOCOLS = ("srgb", "raw")
#: The columns that identify a row: a re-run skips keys already present. A raw row's key holds its
#: noise instead of its sigma (the sigma it was told depends on the image).
KEY = ["dataset", "scene", "frame", "sigma", "method", "map_kind", "seed", "protocol", "noise"]

# --- the CSV ------------------------------------------------------------------------------------------------

def _format_line(row: dict) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([row.get(c, "") for c in COLUMNS])
    return buffer.getvalue()


def _key_of(row: dict) -> tuple:
    protocol = row.get("protocol") or "srgb"
    level = "" if protocol == "raw" else f"{float(row['sigma']):g}"
    return (row["dataset"], row["scene"], row["frame"], level, row["method"], row["map_kind"], str(row["seed"]),
            protocol, row.get("noise") or "")


def row_is_ok(row: dict) -> bool:
    """An ``ok`` row with finite PSNR and SSIM: the only rows a leaderboard may average."""
    if row.get("status") != "ok":
        return False
    try:
        return math.isfinite(float(row["psnr"])) and math.isfinite(float(row["ssim"]))
    except (TypeError, ValueError):
        return False


_HEADER = ",".join(COLUMNS) + "\n"
_SCHEMA_COLUMNS = {4: COLUMNS, 3: COLUMNS_V3, 2: COLUMNS_V2, 1: COLUMNS_V1}
_HEADERS = {n: ",".join(columns) + "\n" for n, columns in _SCHEMA_COLUMNS.items()}
SCHEMA = 4


def _as_row(values: list[str], schema: int) -> dict:
    row = dict(zip(_SCHEMA_COLUMNS[schema], values))
    for column in COLUMNS[len(values):]:
        row[column] = ""
    row["protocol"] = row["protocol"] or "srgb"  # every older row is of the thesis's protocol
    return row


def _row_problem(values: list[str], schema: int) -> str | None:
    """Why a parsed line is not a row of this schema (None when it is one)."""
    columns = _SCHEMA_COLUMNS[schema]
    if len(values) != len(columns):
        return f"has {len(values)} fields, expected {len(columns)}"
    row = dict(zip(columns, values))
    if row["status"] not in ("ok", "failed"):
        return f"has status '{row['status']}' (expected ok or failed)"
    protocol = row.get("protocol") or "srgb"
    if protocol not in PROTOCOLS:
        return f"has protocol '{protocol}' (expected {' or '.join(PROTOCOLS)})"
    if protocol == "raw" and not row.get("noise"):
        return "is a raw-protocol row without its noise profile"
    try:
        sigma = float(row["sigma"]) if row["sigma"] or protocol != "raw" else 0.0
        int(row["seed"])
    except ValueError:
        return f"has sigma '{row['sigma']}' and seed '{row['seed']}', not numbers"
    if not (math.isfinite(sigma) and sigma >= 0):
        return f"has sigma {row['sigma']}"
    for column in _NUMBER_COLUMNS:  # blank or a number (nan too: an ok row with it reads as failed)
        text = row.get(column, "")
        if text:
            try:
                float(text)
            except ValueError:
                return f"has {column} '{text[:20]}', not a number"
    if row["status"] == "ok" and not row.get("seconds"):  # every ok row was timed; a blank one was edited
        return "is an ok row without its seconds"
    return None


#: The score and size columns: each one blank or a number, in every row.
_NUMBER_COLUMNS = ("psnr", "ssim", "seconds", "height", "width", *METRIC_COLUMNS)


@dataclass
class Inspection:
    """What :func:`inspect_results` found in a bench CSV (nothing is changed)."""

    rows: list[dict]
    #: ``""`` (the file ends with a newline or is empty), ``"torn"`` (a cut-off row: cut it)
    #: or ``"unterminated"`` (a complete row without its newline: add it).
    tail: str = ""
    #: byte offset of the tail
    tail_at: int = 0
    #: 4 (this schema), 3 (no protocol: the thesis's), 2 (no colour or ring metrics either),
    #: 1 (jdr 0.1.0: no environment either), or 0 for an empty file
    schema: int = 0


def inspect_results(path: str | os.PathLike, *, dataset: str | None = None,
                    dataset_id: str | None = None) -> Inspection:
    """Read and check a bench CSV without changing it.

    Checks the header against :data:`COLUMNS`, every line's fields, unique keys
    and, when ``dataset``/``dataset_id`` are given, that every row is of that
    dataset. A last line without its newline is classified: a complete valid row
    (``"unterminated"``; included in ``rows``), or a prefix of a row of this
    dataset cut by a kill mid-write (``"torn"``; not included). Anything else is
    refused.

    Raises
    ------
    JdrInputError
        The file is not a bench CSV of this schema (and dataset), naming the problem.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except IsADirectoryError:
        raise JdrInputError(f"{path}: is a folder, not a CSV file") from None
    except OSError as exc:
        raise JdrInputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not raw:
        return Inspection([])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise JdrInputError(f"{path}: not a jdr bench CSV (not UTF-8 text)") from None
    if "\x00" in text:
        raise JdrInputError(f"{path}: not a jdr bench CSV (binary data)")
    schema = next((n for n, header in _HEADERS.items() if text.startswith(header)), 0)
    if not schema:
        first = text.split("\n", 1)[0]
        if "\n" not in text and _HEADER.startswith(first):
            raise JdrInputError(f"{path}: holds only the start of a jdr bench header ('{first[:40]}') and no "
                                "rows: remove it or choose another --out")
        columns = next(csv.reader([first]), [])
        raise JdrInputError(f"{path}: not a jdr bench CSV of this schema (columns {','.join(columns[:6])}...; "
                            f"expected {','.join(COLUMNS[:6])}...)")
    cut = text.rfind("\n") + 1
    body, tail = text[len(_HEADERS[schema]):cut], text[cut:]
    rows, seen = [], {}
    for number, values in enumerate(csv.reader(io.StringIO(body)), start=2):
        problem = _row_problem(values, schema)
        if problem:
            raise JdrInputError(f"{path}: line {number} {problem}: not a jdr bench CSV of this schema")
        rows.append(_as_row(values, schema))
    found = Inspection(rows, "", len(raw), schema)
    _check_rows(path, rows, seen, dataset, dataset_id)
    if tail:
        found.tail_at = len(raw) - len(tail.encode("utf-8"))
        try:
            records = list(csv.reader(io.StringIO(tail)))
        except csv.Error:
            records = None
        if records is not None and len(records) == 1 and _row_problem(records[0], schema) is None:
            found.tail = "unterminated"
            rows.append(_as_row(records[0], schema))
            _check_rows(path, rows[-1:], seen, dataset, dataset_id, first=len(rows) + 1)
        elif dataset is None or _is_torn_row(tail, records, dataset, dataset_id, len(_SCHEMA_COLUMNS[schema])):
            found.tail = "torn"
        else:
            raise JdrInputError(f"{path}: the last line is neither a whole row nor a torn row of this dataset "
                                f"('{tail[:40]}'): not a file this run can complete")
    return found


def _check_rows(path, rows, seen: dict, dataset, dataset_id, first: int = 2) -> None:
    """Unique keys, and (when ``dataset`` is given) rows of this dataset only."""
    for number, row in enumerate(rows, start=first):
        key = _key_of(row)
        if key in seen:
            raise JdrInputError(f"{path}: line {number} repeats the row of line {seen[key]} ({'/'.join(key[1:5])})")
        seen[key] = number
    if dataset is not None:
        foreign = {(r["dataset"], r["dataset_id"]) for r in rows} - {(dataset, dataset_id)}
        if foreign:
            other = ", ".join(f"{n} ({i})" for n, i in sorted(foreign))
            raise JdrInputError(f"{path}: holds results of another dataset ({other}); this run is {dataset} "
                                f"({dataset_id}); choose another --out")


def _is_torn_row(tail: str, records, dataset: str, dataset_id: str, fields: int) -> bool:
    """A prefix of a row of this dataset, cut before its last field ends."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="").writerow([dataset, dataset_id, ""])
    prefix = buffer.getvalue()  # "dataset,dataset_id," as the CSV writer quotes them
    if not (prefix.startswith(tail) or tail.startswith(prefix)):
        return False
    return records is None or len(records) != 1 or len(records[0]) < fields


def read_results(path: str | os.PathLike) -> list[dict]:
    """Rows of a bench CSV as dicts (schema-checked; never changes the file).

    A torn last line (a run killed mid-write) is left out.
    """
    return inspect_results(path).rows


def environment_path(csv_path: str | os.PathLike) -> Path:
    """The environment sidecar of a bench CSV: ``NAME.env.json`` beside ``NAME.csv``."""
    path = Path(csv_path)
    return path.with_name(path.stem + ".env.json")


def read_environments(csv_path: str | os.PathLike) -> dict[str, dict]:
    """The environments of a bench CSV's sidecar, by id; ``{}`` when there is no sidecar.

    Raises
    ------
    JdrInputError
        A sidecar that is not an environment file of this format.
    """
    path = environment_path(csv_path)
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise JdrInputError(f"{path}: unreadable environment file ({type(exc).__name__})") from None
    if not (isinstance(data, dict) and data.get("format") == ENV_FORMAT and isinstance(data.get("environments"),
                                                                                         dict)):
        raise JdrInputError(f"{path}: not a jdr environment file (no \"format\": \"{ENV_FORMAT}\")")
    return data["environments"]


class _ResultFile:
    """The run's CSV: locked, checked, then (only then) repaired; appends whole lines atomically.

    Its environment sidecar (:func:`environment_path`) is checked with it and
    gains this run's environment, atomically, before the first row that names it.
    """

    def __init__(self, path: Path, dataset: str, dataset_id: str):
        self.path, self.dataset, self.dataset_id = path, dataset, dataset_id
        self.fd = None
        self.found = Inspection([])
        self.upgraded = 0
        if path.exists():
            try:
                self.fd = os.open(path, os.O_RDWR | os.O_APPEND)
            except OSError as exc:
                raise JdrInputError(f"{path}: cannot open for writing ({exc.strerror or exc})") from None
            self._lock(self.fd)
            try:
                self.found = inspect_results(path, dataset=dataset, dataset_id=dataset_id)
            except BaseException:
                self.close()
                raise
        try:
            self.environments = read_environments(path)
        except BaseException:
            self.close()
            raise
        self.rows = self.found.rows
        self.keys = {_key_of(r) for r in self.rows}

    def record_environment(self, env_id: str, environment: dict) -> None:
        """Add ``environment`` to the sidecar (temporary file + rename) unless it is there."""
        if self.environments.get(env_id) == environment:
            return
        self.environments = dict(self.environments, **{env_id: environment})
        with atomic_path(environment_path(self.path)) as tmp:
            tmp.write_text(json.dumps({"format": ENV_FORMAT, "csv": self.path.name,
                                       "environments": self.environments}, indent=1, sort_keys=True) + "\n")

    def _lock(self, fd) -> None:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            self.fd = None
            raise JdrInputError(f"{self.path}: another 'jdr bench' is writing this file") from None

    def commit(self) -> None:
        """Make the file ready for appending: create it with its header, or repair its last line."""
        if self.fd is None:
            self._create()
        if 0 < self.found.schema < SCHEMA:  # an older schema: rewrite it with the new columns (empty)
            self.upgraded = len(self.rows)
            self._rewrite(self.rows)
        elif os.fstat(self.fd).st_size == 0:  # an empty file given as --out: ours now, under the lock
            os.write(self.fd, _HEADER.encode())
            os.fsync(self.fd)
        elif self.found.tail == "torn":
            os.ftruncate(self.fd, self.found.tail_at)
            os.fsync(self.fd)
        elif self.found.tail == "unterminated":
            os.write(self.fd, b"\n")
            os.fsync(self.fd)
        self.found.tail = ""

    def _create(self) -> None:
        """A new file, created whole and locked before anyone else can open it."""
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)  # as rectify and leaderboard do
            tmp.write_text(_HEADER)
            fd = os.open(tmp, os.O_RDWR | os.O_APPEND)
            fcntl.flock(fd, fcntl.LOCK_EX)
            try:
                os.link(tmp, self.path)  # fails if the path appeared since: never replaces a file
            except FileExistsError:
                os.close(fd)
                fd = None
        except OSError as exc:
            raise JdrInputError(f"{self.path}: cannot write ({exc.strerror or exc})") from None
        finally:
            tmp.unlink(missing_ok=True)
        if fd is None:
            raise JdrInputError(f"{self.path}: another 'jdr bench' created this file while this run started; "
                                "run again to complete it")
        self.fd = fd

    def append(self, row: dict) -> None:
        key = _key_of(row)
        if key in self.keys:  # the last line of defence of "no key twice"
            raise RuntimeError(f"{self.path}: refusing to write the row {key} a second time")
        line = _format_line(row).encode()
        end = os.lseek(self.fd, 0, os.SEEK_END)
        try:
            written = 0
            while written < len(line):  # a full disk can take part of a row: write it whole or not at all
                written += os.write(self.fd, line[written:])
            os.fsync(self.fd)
        except OSError as exc:
            os.ftruncate(self.fd, end)
            raise JdrInputError(f"{self.path}: cannot write ({os_reason(exc)}); the rows before are kept, a re-run "
                                "computes the rest") from None
        self.keys.add(key)

    def drop(self, keys: set) -> None:
        """Rewrite the file without the rows of ``keys`` (temporary file + rename; lock kept)."""
        self._rewrite([r for r in self.rows if _key_of(r) not in keys])

    def _rewrite(self, keep: list[dict]) -> None:
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            tmp.write_text(_HEADER + "".join(_format_line(r) for r in keep))
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise JdrInputError(f"{self.path}: cannot write ({os_reason(exc)}); it is left as it was") from None
        new_fd = os.open(tmp, os.O_RDWR | os.O_APPEND)
        fcntl.flock(new_fd, fcntl.LOCK_EX)  # locked before it takes the name: no other run slips in
        os.fsync(new_fd)
        os.replace(tmp, self.path)
        os.close(self.fd)
        self.fd, self.rows = new_fd, keep
        self.keys = {_key_of(r) for r in keep}

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None



#: Keys of a row's ``params`` that say where a plugin loads from, not what it computes.
LOCATION_KEYS = ("plugin",)


def _producer_params(params: str | None) -> dict:
    record = json.loads(params or "{}")
    return {k: v for k, v in record.items() if k not in LOCATION_KEYS}


def stale_reason(row: dict, planned_params: str, version: str) -> str:
    """Why ``row`` is not what this jdr would compute for its method ("" if it is).

    A row's producer is its resolved options and, for a built-in method, the jdr version
    (which moves whenever a method's output can change: CHANGELOG.md); for a plugin, the
    digest of its source file instead of the version.
    """
    old, new = _producer_params(row.get("params")), _producer_params(planned_params)
    if "source_sha256" in new and old.get("source_sha256") != new["source_sha256"]:
        return ("its plugin's source changed" if old.get("source_sha256")
                else "no digest of its plugin's source was recorded")
    differ = sorted(k for k in old.keys() | new.keys() if old.get(k) != new.get(k))
    if differ:
        return f"options differ ({', '.join(differ)})"
    if "source_sha256" not in new and (row.get("jdr_version") or "") != version:
        return f"made by jdr {row.get('jdr_version') or '?'} (this is {version})"
    return ""


def _changed_rows(rows: list[dict], tasks: list[dict], path: Path, *, redo: bool, version: str) -> set:
    """The keys of ``rows`` whose producer this run would change (:func:`stale_reason`).

    Without ``redo`` any such row is refused, with how many and why; with it, rows outside
    this run's selection are (they could not be recomputed).
    """
    planned = {t["method"]: t["params"] for t in tasks}
    selected = {_key_of(t) for t in tasks}
    reasons = {}
    for row in rows:
        if row["method"] in planned:
            reason = stale_reason(row, planned[row["method"]], version)
            if reason:
                reasons[_key_of(row)] = (row, reason)
    if not reasons:
        return set()
    groups: dict[tuple, list] = {}
    for row, reason in reasons.values():
        groups.setdefault((row["method"], reason), []).append(row)
    summary = "; ".join(f"{len(g)} of '{method}': {reason}" for (method, reason), g in list(groups.items())[:4])
    if len(groups) > 4:
        summary += f"; and {len(groups) - 4} more groups"
    first = next(iter(reasons.values()))[0]
    if not redo:
        raise JdrInputError(f"{path}: {len(reasons)} row(s) are stale, this jdr would record a different method "
                            f"under the same name ({summary}; first: {first['scene']}/{first['frame']}, git_rev "
                            f"{first['git_rev'] or '?'}): recompute them with --redo-changed, or use another --out")
    outside = [row for key, (row, _) in reasons.items() if key not in selected]
    if outside:
        r = outside[0]
        raise JdrInputError(f"{path}: --redo-changed cannot recompute {len(outside)} stale row(s) outside this "
                            f"selection (first: '{r['method']}' {r['scene']}/{r['frame']}); widen --scenes/--frames/"
                            "--sigmas or use another --out")
    return set(reasons)


@dataclass
class BenchSummary:
    path: Path
    written: int
    skipped: int
    failed: int
    seconds: float
    #: rows of an older-schema file rewritten with the new columns (left empty)
    upgraded: int = 0


