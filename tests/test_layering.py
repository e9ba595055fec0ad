"""molt_core is pure numerics: importing it must not pull in the appliance or the world."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_molt_core_imports_no_world_modules():
    # every module of every subpackage (molt_core.sim too), walked recursively
    code = (
        "import sys, json, pkgutil, importlib, molt_core\n"
        "names = [m.name for m in pkgutil.walk_packages(molt_core.__path__, 'molt_core.')]\n"
        "for n in names:\n"
        "    importlib.import_module(n)\n"
        "bad = [n for n in sys.modules if n.split('.')[0] in ('appliance', 'fastapi', 'serial', 'uvicorn', 'sqlite3', 'threading_unused')]\n"
        "print(json.dumps({'walked': names, 'bad': bad}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    got = json.loads(out.stdout)
    assert got["bad"] == [], f"molt_core pulled in: {got['bad']}"
    on_disk = {".".join(p.relative_to(ROOT).with_suffix("").parts) for p in (ROOT / "molt_core").rglob("*.py")}
    on_disk = {n[: -len(".__init__")] if n.endswith(".__init__") else n for n in on_disk} - {"molt_core"}
    assert set(got["walked"]) == on_disk  # no module (molt_core/sim/*.py among them) left unchecked


def test_molt_core_sources_do_not_import_appliance():
    root = ROOT / "molt_core"
    for path in root.rglob("*.py"):
        text = path.read_text()
        assert "import appliance" not in text and "from appliance" not in text, path


def _imported_modules(path: Path):
    """Every absolute module name a file imports (at any depth: lazy imports count)."""
    import ast
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module
            for alias in node.names:  # ``from appliance.cli import track`` names a module too
                yield f"{node.module}.{alias.name}"


def _layer_violations(root: Path):
    """(file, module) pairs where library code of ``appliance`` imports up: a CLI verb
    (``appliance.cli`` and its verbs) from outside the CLI, or the bench
    (``appliance.bench``) from outside the bench and its verb."""
    bad = []
    for path in sorted((root / "appliance").rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        is_cli = rel.startswith("appliance/cli/") or rel == "appliance/__main__.py"
        is_bench = rel.startswith("appliance/bench/") or rel == "appliance/cli/bench.py"
        for name in _imported_modules(path):
            parts = name.split(".")
            if parts[0] != "appliance" or len(parts) < 2:
                continue
            if not is_cli and parts[1] == "cli":
                bad.append((rel, name))
            if not is_bench and parts[1] == "bench":
                bad.append((rel, name))
    return bad


def test_appliance_library_code_never_imports_a_cli_verb_or_the_bench():
    assert _layer_violations(ROOT) == []


def test_the_layer_check_sees_a_lazy_import_of_a_verb(tmp_path):
    (tmp_path / "appliance" / "bench").mkdir(parents=True)
    (tmp_path / "appliance" / "cli").mkdir()
    (tmp_path / "appliance" / "bench" / "real.py").write_text(
        "def run():\n    from appliance.cli.track import track_source\n    return track_source\n")
    (tmp_path / "appliance" / "daemon.py").write_text("from appliance import bench\nimport appliance.cli\n")
    (tmp_path / "appliance" / "cli" / "bench.py").write_text("from appliance.bench import real\n")  # allowed
    assert sorted(_layer_violations(tmp_path)) == [("appliance/bench/real.py", "appliance.cli.track"),
                                                   ("appliance/bench/real.py", "appliance.cli.track.track_source"),
                                                   ("appliance/daemon.py", "appliance.bench"),
                                                   ("appliance/daemon.py", "appliance.cli")]
