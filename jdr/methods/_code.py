"""Which files a built-in method's output depends on, and their digest.

A row of ``jdr bench`` is current while the code that made it is: for a plugin, its
source file (:attr:`Method.source_sha256`); for a built-in method, this module's
:func:`method_code`: the files the method *owns* that its module reaches, plus every
other file of ``jdr`` but this one (the shared code: maps, noise, metrics, the registry). A method
owns its paper module, the private helpers it imports from ``jdr/methods`` (kernels, the
PyTorch glue, the VST), the networks of ``jdr/learn/models`` and the committed weights
of ``jdr/learn/weights`` it names. "Reaches" is read from the source, without importing
it: the module's ``import`` statements (at any depth, lazy ones included) followed
through the owned files, and string constants that name an owned module
(``"jdr.methods._torch:warm_learned"``) or a weight file's stem (``"ffdnet_prior"``).
So a change to ``zhang2018.py`` changes the digest of ``ffdnet`` and of the joint solver
whose prior it is, not that of ``bilinear``; a change to ``jdr/maps.py`` changes all.
"""

from __future__ import annotations

import ast
import hashlib
from functools import lru_cache
from pathlib import Path

__all__ = ["method_code", "code_digest", "file_sha", "owned_files", "shared_files", "SHARED_METHOD_FILES"]

ROOT = Path(__file__).resolve().parent.parent  # the jdr package
#: The files of ``jdr/methods`` that every method shares (the registry and its contract).
SHARED_METHOD_FILES = ("__init__.py", "_code.py", "_method.py", "_options.py", "_plugins.py", "_rectify.py",
                       "_registry.py")


def _label(path: Path) -> str:
    return "jdr/" + path.relative_to(ROOT).as_posix()


def _repository_label(path: Path) -> str:
    """``path`` relative to the checkout (``benchmark/bench.py``): a digest must not depend on where jdr lies."""
    path = Path(path).resolve()
    return path.relative_to(ROOT.parent).as_posix() if path.is_relative_to(ROOT.parent) else path.as_posix()


@lru_cache(maxsize=1)
def owned_files() -> dict[str, tuple[Path, ...]]:
    """The files a method may own, by dotted module name; a weight file and its card by ``weights:<stem>``."""
    found = {}
    for path in sorted((ROOT / "methods").glob("*.py")):
        if path.name not in SHARED_METHOD_FILES:
            found[f"jdr.methods.{path.stem}"] = (path,)
    for path in sorted((ROOT / "learn" / "models").glob("*.py")):
        if path.name != "__init__.py":
            found[f"jdr.learn.models.{path.stem}"] = (path,)
    for path in sorted((ROOT / "learn" / "weights").glob("*.pt")):
        found[f"weights:{path.stem}"] = tuple(p for p in (path, path.with_suffix(".json")) if p.is_file())
    return found


def shared_files() -> list[Path]:
    """Every ``.py`` file of ``jdr`` that no method owns, less this one (it reads the code, runs none of it)."""
    owned = {p for paths in owned_files().values() for p in paths}
    this = Path(__file__).resolve()
    return [p for p in sorted(ROOT.rglob("*.py")) if p not in owned and p != this and "__pycache__" not in p.parts]


def _resolve(module: str, level: int, name: str | None, package: str) -> str:
    if level == 0:
        return module
    base = package.split(".")[:len(package.split(".")) - level + 1]
    return ".".join(base + ([module] if module else []) + ([name] if name else []))


@lru_cache(maxsize=None)
def _reached_from(dotted: str) -> frozenset[str]:
    """The owned names one owned module's source names directly (imports and string constants)."""
    owned = owned_files()
    if dotted.startswith("weights:"):
        return frozenset()
    path, = owned[dotted]
    package = dotted.rsplit(".", 1)[0]
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            target = _resolve(node.module or "", node.level, None, package)
            names.add(target)
            names.update(f"{target}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            names.add(node.value.split(":")[0])
            names.add(f"weights:{node.value}")
    return frozenset(n for n in names if n in owned and n != dotted)


def _closure(dotted: str) -> list[str]:
    seen, todo = set(), [dotted]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(_reached_from(name))
    return sorted(_label(p) for name in seen for p in owned_files()[name])


def method_code(module: str) -> list[str]:
    """The owned files (``jdr/...`` paths) a method defined in ``module`` (dotted) depends on, sorted.

    A module outside the owned files (a plugin's, a test's) owns nothing: ``[]``.
    """
    return _closure(module) if module in owned_files() else []


@lru_cache(maxsize=None)
def _file_sha(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def file_sha(path: Path) -> str:
    """The sha256 of a file (cached while its mtime and size stay)."""
    stat = path.stat()
    return _file_sha(str(path), stat.st_mtime_ns, stat.st_size)


def code_digest(module: str, *, extra: tuple[Path, ...] = ()) -> str:
    """16 hex digits over the shared files, the files ``module`` owns (:func:`method_code`) and ``extra``."""
    digest = hashlib.sha256()
    labelled = [(_label(p), p) for p in shared_files()]
    labelled += [(label, ROOT.parent / label) for label in method_code(module)]
    labelled += [(_repository_label(p), p) for p in extra]
    for label, path in sorted(labelled):
        digest.update(f"{label}\n{file_sha(path)}\n".encode())
    return digest.hexdigest()[:16]
