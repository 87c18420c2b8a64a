"""Imports run one way: no import circle among the modules of app/, counting imports inside functions."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_no_import_circle_in_app():
    r = subprocess.run([sys.executable, "-m", "scripts.check_imports"], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 import circle(s)" in r.stdout


def test_the_checker_finds_a_circle(tmp_path):
    pkg = tmp_path / "app"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from app.sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from app import a\n")
    r = subprocess.run([sys.executable, "-m", "scripts.check_imports", "--root", str(pkg)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "app.a -> app.sub.b" in r.stdout and "in a function" in r.stdout


def test_the_checker_finds_a_circle_of_es_modules(tmp_path):
    js = tmp_path / "app" / "static" / "js"
    js.mkdir(parents=True)
    (tmp_path / "app" / "__init__.py").write_text("")
    (tmp_path / "app" / "static" / "app.js").write_text('import { a } from "./js/a.js";\na();\n')
    (js / "a.js").write_text('import { b } from "./b.js";\nexport function a() { b(); }\n')
    (js / "b.js").write_text('// imports a back\nimport {\n  a,\n} from "./a.js";\nexport const b = () => a;\n')
    r = subprocess.run([sys.executable, "-m", "scripts.check_imports", "--root", str(tmp_path / "app")], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and "app/static/js/a.js -> app/static/js/b.js" in r.stdout, r.stdout
