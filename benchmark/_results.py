"""The bench's CSV and its invariants.

The schema and its older versions, checking, repairing and appending rows under a lock, the environment sidecar, and
which rows a run must recompute.

Part of ``jdr bench`` (:mod:`benchmark.bench`, whose docstring states the invariants).
"""

from __future__ import annotations

import codecs
import collections
import csv
import fcntl
import io
import itertools
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from jdr.environment import ENV_FORMAT
from jdr.errors import JdrInputError
from jdr.files import atomic_path, os_reason

from . import _index_cache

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
#: Poisson-Gaussian noise on the linear raw mosaic; ``photo``: the demosaicked fisheye with Gaussian noise,
#: :mod:`benchmark._photo`) and the raw noise profile. Rows of older schemas
#: read as protocol ``srgb``.
COLUMNS = COLUMNS_V3 + ["protocol", "noise"]
PROTOCOLS = ("srgb", "raw", "photo")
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

    #: the rows as dicts (all of them, or those ``keep`` chose)
    rows: list[dict]
    #: ``""`` (the file ends with a newline or is empty), ``"torn"`` (a cut-off row: cut it)
    #: or ``"unterminated"`` (a complete row without its newline: add it).
    tail: str = ""
    #: byte offset of the tail
    tail_at: int = 0
    #: 4 (this schema), 3 (no protocol: the thesis's), 2 (no colour or ring metrics either),
    #: 1 (jdr 0.1.0: no environment either), or 0 for an empty file
    schema: int = 0
    #: every row's key (:func:`_key_of`) and whether it is ok (:func:`row_is_ok`), in file order
    present: dict = field(default_factory=dict)
    #: per producer ``(method, params, jdr_version)``: its first row and its rows' keys, in file order
    producers: dict = field(default_factory=dict)
    #: the ``(dataset, dataset_id)`` pairs of the rows
    datasets: set = field(default_factory=set)
    #: the file's :func:`benchmark._index_cache.stamp` when its index came from, or may go to, the cache
    stamp: tuple | None = None
    #: the line number a last line without its newline would have
    next_line: int = 2


#: Rows checked at a time: a bench CSV of any length is read in bounded memory.
_CHUNK_ROWS = 20_000


def inspect_results(path: str | os.PathLike, *, dataset: str | None = None,
                    dataset_id: str | None = None, keep=True) -> Inspection:
    """Read and check a bench CSV without changing it.

    Checks the header against :data:`COLUMNS`, every line's fields, unique keys
    and, when ``dataset``/``dataset_id`` are given, that every row is of that
    dataset. A last line without its newline is classified: a complete valid row
    (``"unterminated"``; included in ``rows``), or a prefix of a row of this
    dataset cut by a kill mid-write (``"torn"``; not included). Anything else is
    refused. The rows are checked a chunk at a time; with ``keep`` false only their keys
    and producers are held (:attr:`Inspection.present`, :attr:`Inspection.producers`), and a
    function ``keep(columns)`` is handed each checked chunk, by column (``{name: [text, ...]}``
    in :data:`COLUMNS`), instead of ``rows`` holding them.

    Raises
    ------
    JdrInputError
        The file is not a bench CSV of this schema (and dataset), naming the problem.
    """
    path = Path(path)
    if keep is False:
        cached = _cached_index(path, dataset, dataset_id)
        if cached is not None:
            return cached
    with _CsvText(path) as text:
        if not text.size:
            return Inspection([])
        schema = _schema_of(path, text.head, text.cut > 0)
        found = Inspection([], "", text.size, schema)
        tail = _check_body(path, found, text, dataset, dataset_id, keep)
    if tail:
        _classify_tail(path, found, tail, dataset, dataset_id, keep)
    if keep is False and not tail:
        found.stamp = _index_cache.stamp(path)
        if found.stamp[0] == found.tail_at:
            _index_cache.store(path, found.stamp, _index_of(found))
    return found


def _check_body(path: Path, found: Inspection, text: _CsvText, dataset, dataset_id, keep) -> str:
    """Check and index the rows up to the last newline, a chunk at a time; return the text after it."""
    schema = found.schema
    records = csv.reader(text.lines(len(_HEADERS[schema])))
    number = 2
    while True:
        chunk = list(itertools.islice(records, _CHUNK_ROWS))
        if not chunk:
            break
        _check_chunk(path, chunk, schema, number)
        _index_chunk(path, found, chunk, schema, number, dataset, dataset_id, keep)
        number += len(chunk)
    found.next_line = number
    return text.tail()


def _classify_tail(path: Path, found: Inspection, tail: str, dataset, dataset_id, keep) -> None:
    """A last line without its newline: a whole row (kept), a torn row of this dataset (left out), or refused."""
    schema, number = found.schema, found.next_line
    found.tail_at = found.tail_at - len(tail.encode("utf-8"))
    try:
        last = list(csv.reader(io.StringIO(tail)))
    except csv.Error:
        last = None
    if last is not None and len(last) == 1 and _row_problem(last[0], schema) is None:
        found.tail = "unterminated"
        _index_chunk(path, found, last, schema, number, dataset, dataset_id, keep)
    elif dataset is None or _is_torn_row(tail, last, dataset, dataset_id, len(_SCHEMA_COLUMNS[schema])):
        found.tail = "torn"
    else:
        raise JdrInputError(f"{path}: the last line is neither a whole row nor a torn row of this dataset "
                            f"('{tail[:40]}'): not a file this run can complete")


def _index_of(found: Inspection) -> dict:
    return dict(schema=found.schema, present=found.present, producers=found.producers, datasets=found.datasets)


def _cached_index(path: Path, dataset, dataset_id) -> Inspection | None:
    """The file's index from the cache (:mod:`benchmark._index_cache`), checked against ``dataset``, or None."""
    try:
        current = _index_cache.stamp(path)
    except OSError:
        return None
    index = _index_cache.load(path, current)
    if index is None:
        return None
    found = Inspection([], "", current[0], index["schema"], index["present"], index["producers"], index["datasets"],
                       current)
    _refuse_foreign(path, found.datasets, dataset, dataset_id)
    return found


def _refuse_foreign(path, datasets: set, dataset, dataset_id) -> None:
    """Refuse rows of another dataset than ``dataset`` (``None``: any dataset will do)."""
    foreign = datasets - {(dataset, dataset_id)} if dataset is not None else set()
    if foreign:
        other = ", ".join(f"{n} ({i})" for n, i in sorted(foreign))
        raise JdrInputError(f"{path}: holds results of another dataset ({other}); this run is {dataset} "
                            f"({dataset_id}); choose another --out")


class _CsvText:
    """A bench CSV opened for reading in bounded memory, refused in one line unless it is UTF-8 without NUL bytes.

    Opening reads it once, a block at a time, to check the encoding and find the end of its last
    line (:attr:`cut`, a byte offset); :meth:`lines` then yields the lines before it, decoded, and
    :meth:`tail` the text after it.
    """

    _BLOCK = 1 << 20

    def __init__(self, path: Path):
        self.path = path
        try:
            self.handle = open(path, "rb")
        except IsADirectoryError:
            raise JdrInputError(f"{path}: is a folder, not a CSV file") from None
        except OSError as exc:
            raise JdrInputError(f"{path}: cannot read ({exc.strerror or exc})") from None
        try:
            self._scan()
        except BaseException:
            self.handle.close()
            raise

    def _scan(self) -> None:
        decoder = codecs.getincrementaldecoder("utf-8")()
        self.size, self.cut, self.head, nul = 0, 0, "", False
        try:
            while block := self.handle.read(self._BLOCK):
                text = decoder.decode(block)
                if len(self.head) < 4096:
                    self.head += text[:4096]
                nul = nul or b"\x00" in block
                newline = block.rfind(b"\n")
                if newline >= 0:
                    self.cut = self.size + newline + 1
                self.size += len(block)
            decoder.decode(b"", final=True)
        except UnicodeDecodeError:
            raise JdrInputError(f"{self.path}: not a jdr bench CSV (not UTF-8 text)") from None
        except OSError as exc:
            raise JdrInputError(f"{self.path}: cannot read ({exc.strerror or exc})") from None
        if nul:
            raise JdrInputError(f"{self.path}: not a jdr bench CSV (binary data)")

    def lines(self, start: int):
        """The lines from byte ``start`` up to :attr:`cut`, each decoded with its newline."""
        self.handle.seek(start)
        position = start
        while position < self.cut:
            line = self.handle.readline()
            if not line:
                return
            position += len(line)
            yield line.decode("utf-8")

    def tail(self) -> str:
        """The text after the last newline (a last line without its newline, or "")."""
        self.handle.seek(self.cut)
        return self.handle.read().decode("utf-8")

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.handle.close()


def _schema_of(path: Path, head: str, has_newline: bool) -> int:
    """The schema whose header begins ``head``, the file's first characters (refused in one line when none does)."""
    schema = next((n for n, header in _HEADERS.items() if head.startswith(header)), 0)
    if schema:
        return schema
    first = head.split("\n", 1)[0]
    if not has_newline and _HEADER.startswith(first):
        raise JdrInputError(f"{path}: holds only the start of a jdr bench header ('{first[:40]}') and no "
                            "rows: remove it or choose another --out")
    columns = next(csv.reader([first]), [])
    raise JdrInputError(f"{path}: not a jdr bench CSV of this schema (columns {','.join(columns[:6])}...; "
                        f"expected {','.join(COLUMNS[:6])}...)")


def _check_chunk(path: Path, chunk: list[list[str]], schema: int, first: int) -> None:
    """Refuse a chunk of records holding a line that is not a row of ``schema`` (:func:`_row_problem`).

    A chunk is checked column by column first; only one that fails there is checked line by
    line, for the first bad line's number and problem.
    """
    if _chunk_is_valid(chunk, schema):
        return
    for number, values in enumerate(chunk, start=first):
        problem = _row_problem(values, schema)
        if problem:
            raise JdrInputError(f"{path}: line {number} {problem}: not a jdr bench CSV of this schema")


def _chunk_is_valid(chunk: list[list[str]], schema: int) -> bool:
    """Whether every record of ``chunk`` passes :func:`_row_problem` (checked a column at a time)."""
    columns = _SCHEMA_COLUMNS[schema]
    if set(map(len, chunk)) != {len(columns)}:
        return False
    values = dict(zip(columns, zip(*chunk)))
    if not set(values["status"]) <= {"ok", "failed"}:
        return False
    protocols = values.get("protocol", ("",) * len(chunk))
    if not set(protocols) <= {"", *PROTOCOLS}:
        return False
    if "raw" in protocols and not all(n for p, n in zip(protocols, values["noise"]) if p == "raw"):
        return False
    try:
        sigmas = {float(v) for v, p in set(zip(values["sigma"], protocols)) if v or p != "raw"}
        set(map(int, set(values["seed"])))
        for column in _NUMBER_COLUMNS:
            if column in values:
                collections.deque(map(float, filter(None, values[column])), maxlen=0)  # each blank or a number
    except ValueError:
        return False
    if not all(math.isfinite(v) and v >= 0 for v in sigmas):
        return False
    return all(seconds for status, seconds in zip(values["status"], values["seconds"]) if status == "ok")


def _index_chunk(path, found: Inspection, chunk: list[list[str]], schema: int, first: int, dataset, dataset_id,
                 keep) -> None:
    """Add a checked chunk's keys and producers to ``found`` (and its rows, as ``keep`` says).

    A repeated key is refused, and (when ``dataset`` is given) a row of another dataset.
    Column by column: a row becomes a dict only where it is kept or first of its producer.
    """
    values = {c: list(map(sys.intern, v)) for c, v in zip(_SCHEMA_COLUMNS[schema], zip(*chunk)) if c in _KEYED}
    blank = [""] * len(chunk)
    protocols = [p or "srgb" for p in values.get("protocol", blank)]
    levels = {(v, p): "" if p == "raw" else sys.intern(f"{float(v):g}") for v, p in set(zip(values["sigma"], protocols))}
    keys = list(zip(values["dataset"], values["scene"], values["frame"],
                    [levels[v, p] for v, p in zip(values["sigma"], protocols)], values["method"], values["map_kind"],
                    values["seed"], map(sys.intern, protocols), values.get("noise", blank)))
    oks = [status == "ok" and _finite(psnr) and _finite(ssim)
           for status, psnr, ssim in zip(values["status"], values["psnr"], values["ssim"])]
    present, producers = found.present, found.producers
    before = len(present)
    present.update(zip(keys, oks))
    if len(present) != before + len(keys):
        _refuse_repeat(path, present, before, keys, first)
    for index, key, producer in zip(itertools.count(), keys,
                                    zip(values["method"], values["params"], values["jdr_version"])):
        entry = producers.get(producer)
        if entry is None:
            producers[producer] = entry = (_as_row(chunk[index], schema), [])
        entry[1].append(key)
    datasets = set(zip(values["dataset"], values["dataset_id"]))
    _refuse_foreign(path, datasets, dataset, dataset_id)
    found.datasets |= datasets
    if keep is True:
        found.rows.extend(_as_row(v, schema) for v in chunk)
    elif keep:
        keep(_as_columns(chunk, schema))


def _as_columns(chunk: list[list[str]], schema: int) -> dict[str, list[str]]:
    """A chunk's records by column, in this schema's columns (as :func:`_as_row` fills an older row's)."""
    columns = {c: list(v) for c, v in zip(_SCHEMA_COLUMNS[schema], zip(*chunk))}
    for column in COLUMNS[len(_SCHEMA_COLUMNS[schema]):]:
        columns[column] = [""] * len(chunk)
    columns["protocol"] = [p or "srgb" for p in columns["protocol"]]
    return columns


#: The columns a stored row is indexed by: its key, its scores' validity and its producer.
_KEYED = frozenset(KEY) | {"status", "psnr", "ssim", "sigma", "params", "jdr_version", "dataset_id"}


def _refuse_repeat(path, present: dict, before: int, keys: list, first: int) -> None:
    """Name the first line of ``keys`` (from line ``first``) whose key an earlier line holds."""
    earlier = {key: number for number, key in enumerate(list(present)[:before], start=2)}
    for number, key in enumerate(keys, start=first):
        if key in earlier:
            raise JdrInputError(f"{path}: line {number} repeats the row of line {earlier[key]} "
                                f"({'/'.join(key[1:5])})")
        earlier[key] = number


def _finite(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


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
                self.found = inspect_results(path, dataset=dataset, dataset_id=dataset_id, keep=False)
            except BaseException:
                self.close()
                raise
        try:
            self.environments = read_environments(path)
        except BaseException:
            self.close()
            raise
        #: the stored rows' keys and whether each is ok; the rows themselves are not held
        self.present = self.found.present
        self.keys = set(self.present)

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
            self.upgraded = len(self.present)
            self._rewrite(set())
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
        if self.found.schema in (0, SCHEMA):  # new, emptied or repaired: its index is whole (kept at close)
            self.found.schema, self.found.stamp = SCHEMA, self.found.stamp or ()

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
        self.present[key] = row_is_ok(row)
        self.found.datasets.add((row["dataset"], row["dataset_id"]))
        entry = self.found.producers.setdefault((row["method"], row["params"], row["jdr_version"]), (row, []))
        entry[1].append(key)

    def drop(self, keys: set) -> None:
        """Rewrite the file without the rows of ``keys`` (temporary file + rename; lock kept)."""
        self._rewrite(keys)

    def _stored_rows(self):
        """The file's rows, read again a line at a time (under the lock: as they were checked)."""
        schema = self.found.schema
        with _CsvText(self.path) as text:
            for values in csv.reader(text.lines(len(_HEADERS[schema]))):
                yield _as_row(values, schema)
            if self.found.tail == "unterminated":
                yield _as_row(next(csv.reader([text.tail()])), schema)

    def _rewrite(self, skip: set) -> None:
        """The file again in this schema, without the rows whose keys are in ``skip``."""
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        try:
            with open(tmp, "w", encoding="utf-8", newline="") as out:
                out.write(_HEADER)
                for row in self._stored_rows():
                    if _key_of(row) not in skip:
                        out.write(_format_line(row))
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise JdrInputError(f"{self.path}: cannot write ({os_reason(exc)}); it is left as it was") from None
        new_fd = os.open(tmp, os.O_RDWR | os.O_APPEND)
        fcntl.flock(new_fd, fcntl.LOCK_EX)  # locked before it takes the name: no other run slips in
        os.fsync(new_fd)
        os.replace(tmp, self.path)
        os.close(self.fd)
        self.fd = new_fd
        # an upgraded file's index holds; after a drop the producers' keys do not: the next run reads it again
        self.found.schema, self.found.tail, self.found.stamp = SCHEMA, "", None if skip else ()
        self.present = self.found.present = {k: ok for k, ok in self.present.items() if k not in skip}
        self.keys = set(self.present)

    def close(self) -> None:
        """Keep the index of the file as this run leaves it (when it was whole), then unlock."""
        if self.fd is not None:
            if self.found.stamp is not None and not self.found.tail and self.found.schema == SCHEMA:
                # under the lock still: the file as this run leaves it
                _index_cache.store(self.path, _index_cache.stamp(self.fd), _index_of(self.found))
            os.close(self.fd)
            self.fd = None



#: Keys of a row's ``params`` that say where a plugin loads from, not what it computes.
LOCATION_KEYS = ("plugin",)


def _producer_params(params: str | None) -> dict:
    record = json.loads(params or "{}")
    return {k: v for k, v in record.items() if k not in LOCATION_KEYS}


def stale_reason(row: dict, planned_params: str, version: str) -> str:
    """Why ``row`` is not what this jdr would compute for its method ("" if it is).

    A row's producer is its resolved options and the digest of the code it ran: for a
    plugin, its source file (``source_sha256``); for a built-in method, the files it runs
    (``code_sha256``: :func:`benchmark._specs.builtin_code_digest`). A built-in row made
    before jdr recorded that digest is judged by the jdr version that made it instead.
    """
    old, new = _producer_params(row.get("params")), _producer_params(planned_params)
    if "source_sha256" in new and old.get("source_sha256") != new["source_sha256"]:
        return ("its plugin's source changed" if old.get("source_sha256")
                else "no digest of its plugin's source was recorded")
    by_code = "code_sha256" in new and "code_sha256" in old
    if by_code and old["code_sha256"] != new["code_sha256"]:
        return "the code its method runs changed"
    differ = sorted(k for k in old.keys() | new.keys() if old.get(k) != new.get(k) and k != "code_sha256")
    if differ:
        return f"options differ ({', '.join(differ)})"
    if "source_sha256" not in new and not by_code and (row.get("jdr_version") or "") != version:
        return f"made by jdr {row.get('jdr_version') or '?'} (this is {version})"
    return ""


def _changed_rows(producers: dict, tasks: list[dict], path: Path, *, redo: bool, version: str,
                  present: dict | None = None) -> set:
    """The keys of the stored rows whose producer this run would change (:func:`stale_reason`).

    ``producers`` is :attr:`Inspection.producers` (``present``, the keys in file order, names the
    first row outside the selection). Without ``redo`` any such row is refused, with how many and
    why; with it, rows outside this run's selection are (they could not be recomputed).
    """
    planned = {t["method"]: t["params"] for t in tasks}
    stale = []  # (first row, keys, reason), in the file order of their first rows
    for (method, _, _), (first, keys) in producers.items():
        if method in planned:
            reason = stale_reason(first, planned[method], version)
            if reason:
                stale.append((first, keys, reason))
    if not stale:
        return set()
    groups: dict[tuple, int] = {}
    for first, keys, reason in stale:
        groups[(first["method"], reason)] = groups.get((first["method"], reason), 0) + len(keys)
    summary = "; ".join(f"{n} of '{method}': {reason}" for (method, reason), n in list(groups.items())[:4])
    if len(groups) > 4:
        summary += f"; and {len(groups) - 4} more groups"
    changed = {key for _, keys, _ in stale for key in keys}
    first = stale[0][0]
    if not redo:
        raise JdrInputError(f"{path}: {len(changed)} row(s) are stale, this jdr would record a different method "
                            f"under the same name ({summary}; first: {first['scene']}/{first['frame']}, git_rev "
                            f"{first['git_rev'] or '?'}): recompute them with --redo-changed, or use another --out")
    outside = changed - {_key_of(t) for t in tasks}
    if outside:
        key = next(k for k in (present or changed) if k in outside)
        raise JdrInputError(f"{path}: --redo-changed cannot recompute {len(outside)} stale row(s) outside this "
                            f"selection (first: '{key[4]}' {key[1]}/{key[2]}); widen --scenes/--frames/"
                            "--sigmas or use another --out")
    return changed


@dataclass
class BenchSummary:
    path: Path
    written: int
    skipped: int
    failed: int
    seconds: float
    #: rows of an older-schema file rewritten with the new columns (left empty)
    upgraded: int = 0


