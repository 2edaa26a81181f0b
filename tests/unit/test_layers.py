# SPDX-License-Identifier: GPL-3.0-or-later
"""Layering of the extension, read from the source with ``ast`` (every import
statement, at module level or inside functions, relative imports resolved):

* ``contact_edit/`` and ``solvers/`` never import Blender (bpy, mathutils, gpu,
  bpy_extras, bl_ui) nor anything from ``operators/`` (no upward import);
* ``contact_edit/`` imports nothing from ``solvers/``;
* the import graphs within ``contact_edit/`` and within ``solvers/`` are acyclic.
"""
import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BLENDER = {"bpy", "mathutils", "gpu", "bpy_extras", "bl_ui"}
LAYERS = ("contact_edit", "solvers")


def module_name(root, path):
    """Dotted name of ``path`` relative to the extension root ('contact_edit.ae';
    a package's __init__ is the package itself)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(root, path):
    """(line, dotted target) of every import in the file at ``path``; relative
    imports resolved against the extension root, ``from pkg import sub`` yields
    ``pkg.sub`` when ``sub`` is a module file, ``pkg`` otherwise."""
    mod = module_name(root, path)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                if node.level - 1 > len(base):
                    raise AssertionError(f"{path}:{node.lineno}: relative import beyond the root")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for a in node.names:
                sub = f"{target}.{a.name}" if target else a.name
                is_module = ((root / sub.replace(".", "/")).with_suffix(".py").is_file()
                             or (root / sub.replace(".", "/") / "__init__.py").is_file())
                out.append((node.lineno, sub if is_module else target))
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name) and node.func.id in {"import_module", "__import__"}))):
            out.append((node.lineno, node.args[0].value))
    return out


def scan(root, layer):
    """{module: [(line, target), ...]} for every .py file under root/layer."""
    files = sorted((root / layer).rglob("*.py"))
    return {module_name(root, p): [(p.relative_to(root), ln, t) for ln, t in imports(root, p)]
            for p in files}


def find_cycle(graph):
    """One cycle of the directed graph {node: set(nodes)} as a list
    [a, b, ..., a], or None."""
    WHITE, GREY, BLACK = 0, 1, 2
    color = dict.fromkeys(graph, WHITE)
    stack = []

    def visit(n):
        color[n] = GREY
        stack.append(n)
        for m in sorted(graph[n]):
            if color.get(m, BLACK) == GREY:
                return stack[stack.index(m):] + [m]
            if color.get(m) == WHITE:
                c = visit(m)
                if c:
                    return c
        stack.pop()
        color[n] = BLACK
        return None

    for n in sorted(graph):
        if color[n] == WHITE:
            c = visit(n)
            if c:
                return c
    return None


def internal_graph(root, layer):
    """Import graph among the modules of one layer.  A module's reference to
    its own package is dropped when it only reaches a submodule through it
    (``from . import tangent`` is the edge to ``tangent``)."""
    found = scan(root, layer)
    graph = {m: set() for m in found}
    for m, imps in found.items():
        for _, _, t in imps:
            # the longest module of this layer that the target names
            parts = t.split(".")
            while parts and ".".join(parts) not in found:
                parts.pop()
            if parts and ".".join(parts) != m:
                graph[m].add(".".join(parts))
    return graph


def cycle_message(layer, graph, root):
    cyc = find_cycle(graph)
    if cyc is None:
        return None
    where = []
    found = scan(root, layer)
    for a, b in zip(cyc[:-1], cyc[1:]):
        lines = sorted({f"{p}:{ln}" for p, ln, t in found[a] if t == b or t.startswith(b + ".")})
        where.append(f"{a} -> {b} ({', '.join(lines) or 'via package'})")
    return f"import cycle in {layer}/: " + " -> ".join(cyc) + "\n  " + "\n  ".join(where)


def violations(root, layer, forbidden_prefixes):
    bad = []
    for imps in scan(root, layer).values():
        for p, ln, t in imps:
            top = t.split(".")[0]
            if top in BLENDER or any(t == f or t.startswith(f + ".") for f in forbidden_prefixes):
                bad.append(f"{p}:{ln} imports {t}")
    return bad


# ---------------------------------------------------------------- the rules
@pytest.mark.parametrize("layer", LAYERS)
def test_no_blender_and_no_upward_import(layer):
    bad = violations(ROOT, layer, ["operators"])
    assert not bad, f"{layer}/ must not import Blender or operators/:\n" + "\n".join(bad)


def test_core_does_not_import_solvers():
    bad = violations(ROOT, "contact_edit", ["solvers"])
    assert not bad, "contact_edit/ must not import solvers/:\n" + "\n".join(bad)


@pytest.mark.parametrize("layer", LAYERS)
def test_no_import_cycle(layer):
    msg = cycle_message(layer, internal_graph(ROOT, layer), ROOT)
    assert msg is None, msg


# ---------------------------------------------------------------- the checker itself
def _write(root, files):
    for name, text in files.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)


def test_checker_finds_lazy_cycles_and_upward_imports(tmp_path):
    _write(tmp_path, {
        "core/__init__.py": "from .a import f\nfrom . import b\n",
        "core/a.py": "from . import b\ndef f():\n    return b\n",
        "core/b.py": "def g():\n    from .c import h\n    return h\n",
        "core/c.py": "def h():\n    from .a import f\n    import bpy\n    from ..operators import x\n",
        "core/d.py": "from . import f\n",      # a name from the package: edge to core
        "operators/__init__.py": "x = 1\n",
    })
    g = internal_graph(tmp_path, "core")
    assert g["core.a"] == {"core.b"}             # 'from . import b' is b, not the package
    assert g["core.d"] == {"core"}
    msg = cycle_message("core", g, root=tmp_path)
    assert msg is not None and "core.a -> core.b -> core.c -> core.a" in msg
    assert "core/c.py:2" in msg
    bad = violations(tmp_path, "core", ["operators"])
    assert bad == ["core/c.py:3 imports bpy", "core/c.py:4 imports operators"]
    # the same layer without the lazy import back to a: no cycle
    (tmp_path / "core/c.py").write_text("def h():\n    return 1\n")
    assert find_cycle(internal_graph(tmp_path, "core")) is None
