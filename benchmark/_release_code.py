"""The code a release step runs, so that a step is stale only when *its* code changed.

A step's record (:func:`step_code`) holds two things:

- ``shared``: one digest of the code every row of the step depends on: jdr's files that no
  method owns (:func:`jdr.methods._code.shared_files`), ``benchmark/`` (less the release
  driver, and less ``benchmark/studies/`` for a step that only benches and tabulates), and
  ``datagen/`` + ``blender_scenes/`` + ``pyproject.toml`` for a step that runs anything but
  ``jdr bench`` and table commands (a render, a calibration, a study);
- ``methods``: the sha256 of each file owned by a method the step runs
  (:func:`jdr.methods._code.method_code`): the methods named by its ``jdr bench --methods``
  (or the bench's default list), none for table commands (``jdr leaderboard``,
  ``benchmark.jointness``, ``benchmark.studies.training_table``, which read CSVs), for data
  commands (``jdr render``, ``calibrate``, ``warp``: datagen imports no method) and for a study
  whose source (and the study modules it imports) neither imports ``jdr.methods`` nor calls
  ``rectify``, ``get_method`` or the bench; every owned file for anything else.

A change to ``shared`` re-runs the step from nothing; a change to ``methods`` alone re-runs
it in place: ``jdr bench --redo-changed`` recomputes just the rows whose method's code
changed (:func:`benchmark._results.stale_reason`), and the table commands run again.
"""

from __future__ import annotations

import ast
import hashlib
import re
import shlex
from pathlib import Path

from jdr.methods import _code
from jdr.methods._code import method_code, owned_files, shared_files

__all__ = ["step_code", "step_methods", "code_changes", "is_table", "TABLE_COMMANDS", "DATA_COMMANDS"]

ROOT = Path(__file__).resolve().parent.parent
#: Commands that read result files and run no method.
TABLE_COMMANDS = (("jdr", "leaderboard"), ("python", "-m", "benchmark.jointness"),
                  ("python", "-m", "benchmark.studies.training_table"))
#: Commands that make datasets (datagen, which runs no method: it imports none).
DATA_COMMANDS = (("jdr", "render"), ("jdr", "calibrate"), ("jdr", "warp"))
#: What a study's source says when it may run a method (any then: the name may be any string).
_RUNS_METHODS = re.compile(r"rectify\(|get_method|run_bench|jdr\.methods|\bmethods?=|import_module|\"bench\"")
_ALL = None


def _words(command: str) -> list[str]:
    try:
        return shlex.split(command)
    except ValueError:
        return command.split()


def _starts(words: list[str], prefixes) -> bool:
    return any(tuple(words[:len(p)]) == p for p in prefixes)


def is_table(command: str) -> bool:
    """Whether ``command`` is one of :data:`TABLE_COMMANDS` (it reads result files and runs no method)."""
    return _starts(_words(command), TABLE_COMMANDS)


def _study_runs_methods(module: str) -> bool:
    """Whether a study (``python -m benchmark.studies.NAME``) or a study module it imports may run a method."""
    seen, todo = set(), [module]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = ROOT / (name.replace(".", "/") + ".py")
        if not path.is_file():
            return True  # a module not found: it may run anything
        seen.add(name)
        source = path.read_text()
        if _RUNS_METHODS.search(source):
            return True
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.ImportFrom):
                target = node.module or ""
                if node.level:
                    target = ".".join(name.split(".")[:-node.level] + ([target] if target else []))
                if target.startswith("benchmark.studies"):
                    todo.append(target)
    return False


def _bench_methods(words: list[str]):
    """The method specs of one ``jdr bench`` command line, or None (all) where they cannot be told."""
    from ._specs import default_methods
    from .cli import _split_methods

    value = next((words[i + 1] for i, w in enumerate(words[:-1]) if w == "--methods"), None)
    protocol = next((words[i + 1] for i, w in enumerate(words[:-1]) if w == "--protocol"), "srgb")
    if protocol == "photo":
        return _ALL  # the photo protocol's own pipelines: judged as a whole
    return list(_split_methods(value)) if value else list(default_methods(protocol))


def step_methods(commands) -> list[str] | None:
    """The method specs a step's commands run (``[]``: none, only tables; None: any method)."""
    found: list[str] = []
    for command in commands:
        words = _words(command)
        if words[:2] == ["jdr", "bench"]:
            specs = _bench_methods(words)
            if specs is _ALL:
                return _ALL
            found += specs
        elif _starts(words, TABLE_COMMANDS + DATA_COMMANDS):
            continue
        elif not (words[:2] == ["python", "-m"] and len(words) > 2 and words[2].startswith("benchmark.studies.")
                  and not _study_runs_methods(words[2])):
            return _ALL
    return found


def _owned_by(specs) -> list[str] | None:
    """The owned files (``jdr/...``) the method specs run; None where one cannot be loaded (all, then)."""
    import inspect

    from jdr.errors import JdrInputError
    from jdr.methods import get_method, split_method_spec

    files = set()
    for spec in specs:
        try:
            name, params = split_method_spec(spec)
            target, _ = get_method(name).routed(params)
        except (JdrInputError, ImportError, ValueError):
            return None
        files.update(method_code(inspect.unwrap(target.function).__module__))
    return sorted(files)


def _shared_digest(*, data_code: bool, studies: bool) -> str:
    from .revision import NOT_CODE

    paths = list(shared_files())
    owned = {p for group in owned_files().values() for p in group}
    folders = ["benchmark"] + (["datagen", "blender_scenes"] if data_code else [])
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            label = path.relative_to(ROOT).as_posix()
            if label in NOT_CODE or "__pycache__" in path.parts or path in owned:
                continue
            if not studies and label.startswith("benchmark/studies/"):
                continue
            paths.append(path)
    if data_code:
        paths.append(ROOT / "pyproject.toml")
    digest = hashlib.sha256()
    for path in sorted(set(paths)):
        digest.update(f"{path.relative_to(ROOT).as_posix()}\n{_code.file_sha(path)}\n".encode())
    return digest.hexdigest()[:16]


def step_code(commands) -> dict:
    """``{"shared": digest, "methods": {file: sha256}}`` for a step's command templates (module docstring)."""
    specs = step_methods(commands)
    only_bench = all(c.startswith("jdr bench ") or is_table(c) for c in commands)
    files = _owned_by(specs) if specs is not None else None
    if files is None:  # any method: every file a method may own
        files = sorted({"jdr/" + p.relative_to(ROOT / "jdr").as_posix()
                        for group in owned_files().values() for p in group})
    return {"shared": _shared_digest(data_code=not only_bench, studies=not only_bench),
            "methods": {label: _code.file_sha(ROOT / label)[:16] for label in files}}


def code_changes(recorded: dict, now: dict) -> tuple[bool, list[str]]:
    """Whether the shared code changed, and which method files did (added, removed or edited), sorted."""
    old, new = recorded.get("methods", {}), now.get("methods", {})
    files = sorted(f for f in old.keys() | new.keys() if old.get(f) != new.get(f))
    return recorded.get("shared") != now.get("shared"), files
