"""The code fingerprint in a result key: every file whose code decides a row.

A stored row is reused only when its key matches, and the key holds this fingerprint, so
an edit to any of these files recomputes the rows it could change:

- every source file of ``ballcatch_env`` and ``controllers``, and the shipped agents;
- the project's own episode code (:data:`ROW_CODE`: the episode loop, the chunk runner, the
  controller builders and the per-process controller cache);
- a plug-in's module and, transitively, every module it imports (``import x``, ``from x
  import y``, relative imports included) whose file lies outside the standard library and
  site-packages (the user's own helpers). Imports the source does not spell out
  (``importlib.import_module`` with a computed name, ``exec``) are not seen: a plug-in that
  loads code that way must be given a fresh ``--out`` after an edit.

Installed packages (numpy, torch, stable-baselines3, ...) are not hashed: their versions are
not part of the key.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import site
import sysconfig
from pathlib import Path
from typing import Any

from .builtins import package_dir

__all__ = ["ROW_CODE", "code_hash", "plugin_sources", "project_hash"]

#: Files of ``benchmarks`` whose code decides a row, relative to the package.
ROW_CODE = ("episodes.py", "success_map/chunks.py", "success_map/builtins.py", "success_map/specs.py",
            "success_map/workers.py")


def _hash_files(h: Any, root: Path | None, paths: list[Path]) -> None:
    """Names (relative to ``root``, or the bare name) and contents of ``paths``."""
    for p in sorted(set(paths)):
        if p.is_file():
            name = p.resolve().relative_to(root.resolve()) if root is not None else Path(p.name)
            h.update(str(name).encode())
            h.update(p.read_bytes())


def project_hash() -> Any:
    """The sha256 state after the project's row code (module docstring): read every file once.

    :func:`code_hash` continues a copy of it, so a run that fingerprints several controllers
    reads the project's sources and agents once (:func:`.specs.resolve_specs`).
    """
    h = hashlib.sha256()
    for pkg in ("ballcatch_env", "controllers"):
        root = package_dir(pkg)
        _hash_files(h, root.parent, [p for p in root.rglob("*")
                                     if p.suffix in (".py", ".zip", ".pkl", ".json")
                                     and "__pycache__" not in p.parts])
    bench = package_dir("benchmarks")
    _hash_files(h, bench.parent, [bench / f for f in ROW_CODE])
    return h


def code_hash(extra: list[Path], project: Any = None) -> str:
    """Hash of the project's row code (module docstring) and the ``extra`` files.

    ``project`` is a :func:`project_hash` of this run (read now if not given); it is copied,
    never changed.
    """
    h = (project_hash() if project is None else project).copy()
    _hash_files(h, None, extra)
    return h.hexdigest()[:16]


def _installed_roots() -> tuple[Path, ...]:
    paths = sysconfig.get_paths()
    roots = [paths.get(k) for k in ("stdlib", "platstdlib", "purelib", "platlib")]
    roots += list(getattr(site, "getsitepackages", list)()) + [site.getusersitepackages()]
    return tuple(Path(r).resolve() for r in roots if r)


def _imported_names(source: Path, package: str | None) -> list[str]:
    """Module names the file imports, relative imports resolved against ``package``."""
    tree = ast.parse(source.read_bytes(), filename=str(source))
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = (package or "").split(".")
                if node.level > 1:
                    parts = parts[:-(node.level - 1)]
                base = ".".join([p for p in parts if p] + ([base] if base else []))
            if base:
                names.append(base)
                names += [f"{base}.{a.name}" for a in node.names if a.name != "*"]
    return names


def _origin(name: str) -> tuple[Path, str | None] | None:
    """The source file of module ``name`` and its package, or None (not found, not a file)."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError, AttributeError):
        return None
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return None
    package = name if spec.submodule_search_locations is not None else name.rpartition(".")[0]
    return Path(spec.origin).resolve(), package or None


def plugin_sources(module: str) -> list[Path]:
    """The plug-in module's file and the files of what it imports from outside the standard
    library and site-packages, transitively (module docstring)."""
    installed = _installed_roots()
    first = _origin(module)
    if first is None:
        return []
    seen: dict[Path, str | None] = {}
    todo = [first]
    while todo:
        path, package = todo.pop()
        if path in seen or any(path.is_relative_to(r) for r in installed):
            continue
        seen[path] = package
        for name in _imported_names(path, package):
            found = _origin(name)
            if found is not None:
                todo.append(found)
    return sorted(seen)
