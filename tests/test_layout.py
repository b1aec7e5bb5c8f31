"""The layout's rules, checked on the source (AST), so they stay true:

- flight code (``companion/``) never imports the simulators (``sitl``); the CLI names sitl
  subcommands only as strings, loaded when asked for;
- the pure law (every module of ``companion/law/``) imports no I/O, clock or autopilot library, and
  nothing of ``companion`` outside ``companion/law/``;
- imports point one way inside ``companion/``: the autopilot backends and the peer bus know
  nothing of each other, of the loop or of the field tools; the field tools never import the loop;
- ``sitl/jsbsim/mavlink_face*`` never imports the server that drives it;
- no module is much over 400 lines.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MAX_LINES = 420
#: modules allowed over MAX_LINES, with the reason (each one is a debt, not a precedent)
OVERSIZE_OK: dict[str, str] = {}
PURE_LAW = tuple(sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "companion" / "law").glob("*.py")))
IMPURE = {"pymavlink", "mavsdk", "jsbsim", "socket", "time", "os", "asyncio", "threading", "subprocess", "random"}


def _modules(top: str) -> list[Path]:
    return sorted(p for p in (ROOT / top).rglob("*.py") if "__pycache__" not in p.parts)


def _rel(p: Path) -> str:
    return p.relative_to(ROOT).as_posix()


def _package(p: Path) -> str:
    return ".".join(p.relative_to(ROOT).with_suffix("").parts)


def _imports(p: Path) -> set[str]:
    """Every module ``p`` imports, anywhere in the file (lazy imports included), absolute names."""
    tree = ast.parse(p.read_text(), str(p))
    pkg = _package(p).split(".")
    if p.name != "__init__.py":
        pkg = pkg[:-1]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)   # `from . import x` imports a module too
    return out


def test_flight_code_never_imports_the_simulators():
    bad = {_rel(p): sorted(m for m in _imports(p) if m == "sitl" or m.startswith("sitl."))
           for p in _modules("companion")}
    assert not {k: v for k, v in bad.items() if v}


def test_the_pure_law_imports_no_io_clock_or_autopilot_library():
    for rel in PURE_LAW:
        mods = {m.split(".")[0] for m in _imports(ROOT / rel)}
        assert not mods & IMPURE, f"{rel} imports {sorted(mods & IMPURE)}"
        outside = sorted(m for m in _imports(ROOT / rel) if m.startswith("companion") and
                         not m.startswith("companion.law"))
        assert not outside, f"{rel} imports {outside}: the law imports nothing of companion outside companion/law/"


@pytest.mark.parametrize("package, forbidden", [
    ("companion/autopilot", ("companion.peers", "companion.field", "companion.loop", "companion.process",
                             "companion.tick", "companion.cli")),
    ("companion/peers", ("companion.autopilot", "companion.field", "companion.loop", "companion.process",
                         "companion.tick", "companion.cli")),
    ("companion/field", ("companion.loop", "companion.process", "companion.tick")),
])
def test_imports_point_one_way(package, forbidden):
    bad = {}
    for p in _modules(package):
        hits = sorted(m for m in _imports(p) if m.startswith(forbidden))
        if hits:
            bad[_rel(p)] = hits
    assert not bad


def test_the_mavlink_face_does_not_import_its_server():
    for p in (ROOT / "sitl/jsbsim").glob("mavlink_*.py"):
        assert not any(m.startswith("sitl.jsbsim.server") for m in _imports(p)), _rel(p)


def test_mavsdk_is_imported_only_by_the_px4_backend_and_pymavlink_not_by_it():
    for p in _modules("companion"):
        mods = {m.split(".")[0] for m in _imports(p)}
        if "mavsdk" in mods:
            assert _rel(p).startswith("companion/autopilot/px4"), _rel(p)
        if _rel(p).startswith("companion/autopilot/px4"):
            assert "pymavlink" not in mods, f"{_rel(p)}: PX4 goes through MAVSDK only"


def test_no_module_is_much_over_400_lines():
    long = {}
    for top in ("companion", "sitl", "tools"):
        for p in _modules(top):
            n = len(p.read_text().splitlines())
            if n > MAX_LINES and _rel(p) not in OVERSIZE_OK:
                long[_rel(p)] = n
    assert not long, f"split these by responsibility: {long}"
    for rel in OVERSIZE_OK:
        assert (ROOT / rel).exists(), f"{rel} is gone: drop it from OVERSIZE_OK"


def test_the_cli_loads_every_subcommand_lazily_from_a_module_that_exists():
    from companion.cli import SUBCOMMANDS
    for name, (module, _) in SUBCOMMANDS.items():
        path = ROOT / (module.replace(".", "/") + ".py")
        assert path.exists(), f"orbit {name}: {module} does not exist"
    tree = ast.parse((ROOT / "companion/cli.py").read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert all((n.module or "").startswith(("__future__", "argparse", "sys")) or n.level for n in top
               if isinstance(n, ast.ImportFrom)) and all(a.name in ("argparse", "sys") for n in top
                                                          if isinstance(n, ast.Import) for a in n.names)
