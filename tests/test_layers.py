"""The layers' import rules (docs/architecture.md), read from the source with ast: each layer
imports only the layers its row names, so no library module imports a command and the layers form
no cycle; and no module imports another module's private names."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# what each layer may import (besides itself, the standard library, third-party packages and the
# package root ``zfwarp``: its version and lazy exports); docs/architecture.md's table
ALLOWED = {
    "kernels": set(),
    "config": {"kernels"},  # Warp's process-wide options, set by kernels.overloads before Warp starts
    "fluid": {"config", "kernels"},
    "coupling": {"config", "fluid", "kernels"},
    "structure": {"config", "kernels"},
    "valve": {"config", "structure"},
    "builders": {"config", "structure", "valve"},
    "analysis": {"config", "structure", "valve"},
    "boundary": {"config", "analysis"},
    "timestepping": {"config", "kernels", "fluid", "coupling", "structure", "builders", "boundary"},
    "output": {"config", "fluid", "structure", "analysis", "timestepping"},
    "scene": {"config", "fluid", "coupling", "structure", "builders", "valve", "boundary", "timestepping", "output"},
    "studies": {"config", "scene", "valve", "analysis", "output"},
    "performance": {"config", "scene", "kernels", "fluid", "coupling", "structure", "timestepping"},
    "verification": {"config", "scene", "kernels", "fluid", "coupling", "structure", "builders", "analysis",
                     "timestepping"},
}
LIBRARY = set(ALLOWED)


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[0] == "kernels":  # imported as zfwarp.kernels (pyproject.toml)
        parts.insert(0, "zfwarp")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer(module: str) -> str | None:
    """The layer of a zfwarp module: its package, but for the scene (``zfwarp.config.scene``), the
    structure builders with the [structure] block that names them, and the commands (the top-level
    modules); None for the package root and for what is not zfwarp."""
    parts = module.split(".")
    if parts[0] != "zfwarp" or len(parts) == 1:
        return None
    if parts[1:3] == ["config", "scene"]:
        return "scene"
    if parts[1] == "structure" and len(parts) > 2 and parts[2] in ("builders", "config"):
        return "builders"
    if (ROOT / "zfwarp" / parts[1]).is_dir() or parts[1] == "kernels":
        return parts[1]
    return "commands"


def _is_module(name: str) -> bool:
    path = ROOT / name.replace("zfwarp.kernels", "kernels").replace(".", "/")
    return path.with_suffix(".py").is_file() or path.is_dir()


def _imports(path: Path):
    """(module imported, name imported from it or None) of every import in the file, lazy ones too."""
    package = _module(path).rsplit(".", 1)[0] if path.name != "__init__.py" else _module(path)
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from ((alias.name, None) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parents = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(parents + ([base] if base else []))
            for alias in node.names:
                full = f"{base}.{alias.name}"
                yield (full, None) if _is_module(full) else (base, alias.name)


def _sources():
    return sorted([*(ROOT / "zfwarp").rglob("*.py"), *(ROOT / "kernels").rglob("*.py")])


def test_each_layer_imports_only_what_its_row_allows():
    wrong = []
    for path in _sources():
        mine = layer(_module(path))
        if mine not in LIBRARY:
            continue
        for module, _ in _imports(path):
            theirs = layer(module)
            if theirs is not None and theirs != mine and theirs not in ALLOWED[mine]:
                wrong.append(f"{path.relative_to(ROOT)} ({mine}) imports {module} ({theirs})")
    assert not wrong, "\n".join(wrong)


def test_the_layers_form_no_cycle_and_no_library_layer_imports_a_command():
    done, path = set(), []

    def visit(node):
        assert node not in path, f"a cycle: {' -> '.join(path[path.index(node):] + [node])}"
        if node in done:
            return
        path.append(node)
        for other in ALLOWED[node]:
            visit(other)
        path.pop()
        done.add(node)

    for node in ALLOWED:
        visit(node)
    assert all("commands" not in allowed for allowed in ALLOWED.values())


def test_no_module_imports_another_modules_private_names():
    """A private name (``_x``, not ``__x__``) is its module's own, a private module its package's:
    nothing else imports them."""
    wrong = []
    for path in _sources():
        package = _module(path).rsplit(".", 1)[0] if path.name != "__init__.py" else _module(path)
        for module, name in _imports(path):
            if not module.startswith("zfwarp"):
                continue
            parts = [*module.split("."), *([name] if name else [])]
            first = next((i for i, part in enumerate(parts) if part.startswith("_") and not part.startswith("__")),
                         None)
            if first is not None and ".".join(parts[:first]) != package:  # its owner: what holds the name
                wrong.append(f"{path.relative_to(ROOT)} imports {module}{'.' + name if name else ''}")
    assert not wrong, "\n".join(wrong)


def test_the_rules_see_what_they_check():
    """The reader of the imports finds a relative import's module and a name's module, and the
    layers name every library package, so a rule cannot pass by reading nothing."""
    assert ("zfwarp.kernels.overloads", "declare_point_overloads") in set(_imports(ROOT / "kernels" / "spread.py"))
    assert ("zfwarp.kernels.overloads", None) in set(_imports(ROOT / "zfwarp" / "config" / "device.py"))
    packages = {p.name for p in (ROOT / "zfwarp").iterdir() if (p / "__init__.py").is_file()}
    assert packages | {"kernels", "scene", "builders"} == LIBRARY
    assert layer("zfwarp.simulate") == "commands" and layer("zfwarp.structure.builders.valve") == "builders"


def test_a_point_kernels_vector_arrays_are_the_ones_its_module_declares():
    """``declare_point_overloads(kernel, *names)``: the named Any arrays hold vec3 of the precision,
    the other Any arrays its scalar; a name the kernel has no Any array of is refused."""
    import pytest
    import warp as wp

    from zfwarp.kernels import forces
    from zfwarp.kernels.overloads import declare_point_overloads

    for overload in forces.target_forces.overloads.values():
        vectors = {a.label for a in overload.adj.args
                   if wp.types.is_array(a.type) and wp.types.type_is_vector(a.type.dtype)}
        assert vectors == {"points", "target_position", "forces"}
        assert wp.types.type_is_float(next(a.type.dtype for a in overload.adj.args if a.label == "stiffness"))
    with pytest.raises(TypeError, match="positions not among its Any arrays"):
        declare_point_overloads(forces.target_forces, "positions")
