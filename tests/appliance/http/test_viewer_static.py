"""The viewer's files without a browser: the scripts parse, and nothing is loaded from outside."""
import re
import shutil
import subprocess
from html.parser import HTMLParser

import pytest

from appliance.http.app import STATIC_DIR

SCRIPTS = ("viewer.js", "viewer-panels.js", "viewer-controls.js", "viewer-insights.js", "viewer-share.js")


@pytest.mark.parametrize("name", SCRIPTS)
def test_scripts_parse(name):
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is absent (it comes with npm, which `make viewer` needs)")
    r = subprocess.run([node, "--check", str(STATIC_DIR / name)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("src", "href") and v:
                self.refs.append(v)


def test_page_refers_only_to_the_box():
    html = (STATIC_DIR / "index.html").read_text(encoding="utf-8")
    parser = _Refs()
    parser.feed(html)
    assert parser.refs and all(r.startswith("/") and not r.startswith("//") for r in parser.refs), parser.refs
    for ref in parser.refs:
        if ref.startswith("/static/") and "/vendor/" not in ref:
            assert (STATIC_DIR / ref[len("/static/"):]).is_file(), ref
    for name in SCRIPTS + ("viewer.css", "viewer-more.css", "gone.html", "manifest.webmanifest"):
        text = (STATIC_DIR / name).read_text(encoding="utf-8")
        assert not re.search(r"(https?:)?//[a-z0-9.-]+\.[a-z]{2,}/", text.replace("http://www.w3.org/2000/svg", "")), name
