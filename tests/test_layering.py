"""molt_core is pure numerics: importing it must not pull in the appliance or the world."""
import subprocess
import sys


def test_molt_core_imports_no_world_modules():
    code = (
        "import sys, pkgutil, importlib, molt_core\n"
        "for m in pkgutil.iter_modules(molt_core.__path__):\n"
        "    importlib.import_module('molt_core.' + m.name)\n"
        "bad = [n for n in sys.modules if n.split('.')[0] in ('appliance', 'fastapi', 'serial', 'uvicorn', 'sqlite3', 'threading_unused')]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"molt_core pulled in: {out.stdout.strip()}"


def test_molt_core_sources_do_not_import_appliance():
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "molt_core"
    for path in root.rglob("*.py"):
        text = path.read_text()
        assert "import appliance" not in text and "from appliance" not in text, path
