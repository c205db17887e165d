"""The project's layering, checked from the source: every import statement counts, lazy ones inside functions
and ``TYPE_CHECKING`` ones included.

Rules (README, "Architecture"):
- ``apps/`` wires everything; nothing outside it imports ``neuroflyer.apps``.
- the core (``neuroflyer/``) imports no project folder, except its ``__init__.py``: the public face, which
  re-exports the public names from their homes (``FACE_IMPORTS``); no project file imports them from it.
- every other folder imports only the folders ``ALLOWED`` names for it (library code lives where its users
  may import it: the closed loop and the backends in ``processes/``, the emulator controller, energy model,
  run configurations and frontier in ``netx/``, the controller protocol and stress suite in ``envs/``).
- ``envs/`` and ``models/`` import no Lava; ``train/`` imports no Lava and no Lava process.
- the top-level folders form no import cycle.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

FOLDERS = ("envs", "models", "train", "netx", "processes", "apps")
"""Top-level project folders, installed as ``neuroflyer.<folder>``; ``neuroflyer/`` itself is the core."""
CORE = "core"
NO_LAVA = ("envs", "models", "train")
ALLOWED = {
    "envs": {CORE},
    "models": {"envs", CORE},
    "train": {"models", "envs", CORE},
    "netx": {"models", "envs", CORE},
    "processes": {"netx", "models", "envs", CORE},
    "apps": {*FOLDERS, CORE},
    CORE: {CORE},
}
"""Which folders each folder may import (itself always): a strict order, so no cycle can form."""
NO_ENVS = (
    "netx/host.py",
    "netx/recipe.py",
    "netx/convert.py",
    "netx/fit.py",
    "netx/actor_layout.py",
    "netx/blocks.py",
    "netx/conversion_report.py",
    "netx/neuron_scales.py",
    "netx/rescale.py",
    "netx/emulator.py",
    "netx/emulator_counts.py",
    "netx/emulator_synapses.py",
    "netx/dither.py",
    "netx/fixed_point.py",
    "netx/metadata.py",
    "netx/network.py",
)
"""netx files that know no Astrobee: the codec, the conversion and the emulator import no envs/."""
FACE = "neuroflyer/__init__.py"
FACE_IMPORTS = {"processes", "netx", "models", CORE}
"""What the public face may import: the homes of the names it re-exports."""


def folder_of(module: str) -> str | None:
    """The project folder a dotted module name belongs to (None for a third-party module)."""
    parts = module.split(".")
    if parts[0] != "neuroflyer":
        return None
    return parts[1] if len(parts) > 1 and parts[1] in FOLDERS else CORE


def imports(root: Path) -> dict[str, list[tuple[str, str]]]:
    """{folder: [(file, imported module), ...]} for every .py file of the project under ``root``."""
    found: dict[str, list[tuple[str, str]]] = defaultdict(list)
    for folder in (*FOLDERS, "neuroflyer"):
        for path in sorted((root / folder).rglob("*.py")):
            owner = CORE if folder == "neuroflyer" else folder
            package = _package_of(path, root)
            for module in _imported_modules(ast.parse(path.read_text(), str(path)), package):
                found[owner].append((str(path.relative_to(root)), module))
    return found


def violations(root: Path) -> list[str]:
    """Every broken rule, one line each (empty when the layering holds)."""
    out = []
    edges: dict[str, set[str]] = defaultdict(set)
    face_names = {f"neuroflyer.{name}" for name in _public_names(root / FACE)}
    for owner, pairs in imports(root).items():
        for path, module in pairs:
            target = folder_of(module)
            if owner != "apps" and target == "apps":
                out.append(f"{path}: imports {module}; nothing outside apps/ may import apps")
            if path == FACE:
                if target not in (None, *FACE_IMPORTS):
                    out.append(f"{path}: imports {module}; the public face re-exports from {FACE_IMPORTS}")
                continue
            if owner == CORE and target not in (None, CORE):
                out.append(f"{path}: imports {module}; the core imports no project folder")
            if module in face_names:
                out.append(f"{path}: imports {module}; import it from its home, not from the public face")
            if owner in NO_LAVA and (module == "lava" or module.startswith("lava.")):
                out.append(f"{path}: imports {module}; {owner}/ imports no Lava")
            if path in NO_ENVS and target == "envs":
                out.append(
                    f"{path}: imports {module}; the codec, the conversion and the emulator know no envs/"
                )
            if owner == "train" and target == "processes":
                out.append(f"{path}: imports {module}; train/ imports no Lava process")
            elif (
                owner not in (CORE, "apps")
                and target not in (None, owner, *ALLOWED[owner])
                and target != "apps"
            ):
                allowed = ", ".join(sorted(f"{f}/" for f in ALLOWED[owner] - {CORE}) + ["the core"])
                out.append(f"{path}: imports {module}; {owner}/ imports only {allowed}")
            if target is not None and target != owner:
                edges[owner].add(target)
    out += [f"import cycle between folders: {' -> '.join(cycle)}" for cycle in _cycles(edges)]
    return out


def _public_names(face: Path) -> list[str]:
    """The names in the public face's ``__all__``."""
    for node in ast.walk(ast.parse(face.read_text())):
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in node.targets):
            return [elt.value for elt in node.value.elts if elt.value != "__version__"]
    return []


def _package_of(path: Path, root: Path) -> str:
    """The package a file's relative imports start from (its folder, as installed under ``neuroflyer``)."""
    parts = list(path.relative_to(root).parent.parts)
    return ".".join(["neuroflyer", *(parts[1:] if parts[0] == "neuroflyer" else parts)])


def _imported_modules(tree: ast.AST, package: str) -> list[str]:
    modules = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                prefix = ".".join(base + ([node.module] if node.module else []))
            else:
                prefix = node.module or ""
            # `from neuroflyer import apps` imports the folder itself, so each name counts too.
            modules += [prefix] + [f"{prefix}.{alias.name}" for alias in node.names if prefix == "neuroflyer"]
    return modules


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected group of folders (depth-first search from each folder)."""
    cycles, seen = [], set()
    for start in sorted(edges):
        stack = [(start, [start])]
        while stack:
            node, path = stack.pop()
            for nxt in sorted(edges.get(node, ())):
                if nxt == start:
                    key = frozenset(path)
                    if key not in seen:
                        seen.add(key)
                        cycles.append([*path, start])
                elif nxt not in path:
                    stack.append((nxt, [*path, nxt]))
    return cycles
