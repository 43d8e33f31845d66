"""The wheel installs one namespace, `sojourn`, with every package, data file and entry point."""

from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile

from conftest import ROOT


def test_pyproject_lists_every_package_folder():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(conf["packages"])
    found = set()
    for top, dotted in conf["package-dir"].items():
        for init in (ROOT / dotted).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / dotted)
            found.add(".".join([top, *rel.parts]) if rel.parts else top)
    assert found - listed == set(), "add these to [tool.setuptools] packages"


def test_wheel_has_the_namespace_and_nothing_generic(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(tmp_path)],
                   check=True, capture_output=True)
    wheel = next(tmp_path.glob("sojourn-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"sojourn", wheel.name.split("-")[0] + "-" + wheel.name.split("-")[1] + ".dist-info"}
    assert "sojourn/core/node.py" in names and "sojourn/plugins/tf/__init__.py" in names
    assert "sojourn/schemas/json/sojourn.LaserScan.json" in names
    meta = next(n for n in names if n.endswith("entry_points.txt"))
    entry_points = zipfile.ZipFile(wheel).read(meta).decode()
    assert "[sojourn.plugins]" in entry_points and "tf = sojourn.plugins.tf:TfService" in entry_points
    assert "sojourn = sojourn.core.cli:main" in entry_points
