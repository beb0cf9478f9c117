"""The layout rules of README.md's "Layout", checked on the source: which package may import which.

Every module under src/dexteach is parsed with `ast`; every import counts, at any depth (lazy imports inside
functions too), relative ones resolved. ``from dexteach import make_vec`` / ``TASKS`` count as importing
``dexteach.tasks`` (what the package's lazy ``__getattr__`` does). A failure lists each offending file:line.
"""

import ast
from pathlib import Path

import dexteach

SRC = Path(dexteach.__file__).parent
LAZY = {"dexteach.make_vec": "dexteach.tasks", "dexteach.TASKS": "dexteach.tasks"}
FORBIDDEN = {  # package -> what it must not import
    "dexteach.rl": ("dexteach.sim", "dexteach.tasks", "dexteach.demos"),  # only the VecEnv, DemoData protocols
    "dexteach.sim": ("dexteach.tasks", "dexteach.demos", "dexteach.rl"),
    "dexteach.tasks": ("dexteach.demos", "dexteach.rl"),
}


def _module_name(path: Path, src: Path) -> str:
    parts = list(path.relative_to(src.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, src: Path) -> list[tuple[int, str]]:
    """(line, imported module) of every import in the file; ``from M import n`` gives ``M`` and ``M.n``."""
    name = _module_name(path, src)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            out.append((node.lineno, base))
            out += [(node.lineno, LAZY.get(f"{base}.{alias.name}", f"{base}.{alias.name}")) for alias in node.names]
    return out


def _inside(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def violations(src: Path = SRC) -> list[str]:
    """One ``file:line: ...`` per import that breaks a rule (the first name that does, per line)."""
    found: dict[tuple[str, int], str] = {}
    for path in sorted(src.rglob("*.py")):
        owner = next((p for p in FORBIDDEN if _inside(_module_name(path, src), p)), None)
        if owner is None:
            continue
        where = path.relative_to(src.parent).as_posix()
        for line, module in _imports(path, src):
            bad = next((f for f in FORBIDDEN[owner] if _inside(module, f)), None)
            if bad and (where, line) not in found:
                found[where, line] = f"{where}:{line}: {owner} imports {module} ({bad} is off limits)"
    return sorted(found.values())


def test_imports_point_one_way():
    found = violations()
    assert not found, "layout rule broken (README.md, Layout; paths under src/):\n" + "\n".join(found)


def test_the_checker_sees_lazy_relative_and_package_imports(tmp_path):
    """The rule check itself: imports inside functions, relative ones and ``from dexteach import make_vec``."""
    pkg = tmp_path / "dexteach"
    (pkg / "rl").mkdir(parents=True)
    (pkg / "tasks").mkdir()
    (pkg / "rl" / "__init__.py").write_text("")
    (pkg / "rl" / "a.py").write_text("def f():\n    from ..demos import selector\n")
    (pkg / "rl" / "b.py").write_text("import os\n\n\ndef g():\n    from dexteach import make_vec\n")
    (pkg / "tasks" / "c.py").write_text("from dexteach.rl.demos import DemoData\nfrom dexteach.sim import rig\n")
    assert violations(pkg) == [
        "dexteach/rl/a.py:2: dexteach.rl imports dexteach.demos (dexteach.demos is off limits)",
        "dexteach/rl/b.py:5: dexteach.rl imports dexteach.tasks (dexteach.tasks is off limits)",
        "dexteach/tasks/c.py:1: dexteach.tasks imports dexteach.rl.demos (dexteach.rl is off limits)",
    ]  # c.py:2 (tasks -> sim) is allowed
