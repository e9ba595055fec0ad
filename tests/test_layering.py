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
