"""The package itself: its version agrees with the workspace's, it ships its typing
marker, and the stub of the compiled module names everything the module has."""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import coincide
from coincide import _native

PKG = Path(coincide.__file__).resolve().parent


def test_the_version_is_the_workspaces_and_the_pyprojects(root):
    pyproject = tomllib.loads((root / "python" / "pyproject.toml").read_text())
    cargo = tomllib.loads((root / "Cargo.toml").read_text())
    assert pyproject["project"]["version"] == cargo["workspace"]["package"]["version"]
    assert coincide.__version__ == pyproject["project"]["version"]


def test_the_package_is_typed_and_its_native_stub_is_complete():
    assert (PKG / "py.typed").exists()
    stub = ast.parse((PKG / "_native.pyi").read_text())
    named = {
        n.name
        for n in stub.body
        if isinstance(n, (ast.FunctionDef, ast.ClassDef))
    } | {
        t.id
        for n in stub.body
        if isinstance(n, ast.AnnAssign)
        for t in [n.target]
        if isinstance(t, ast.Name)
    }
    public = {n for n in dir(_native) if not n.startswith("_")}
    assert public <= named, f"not in _native.pyi: {sorted(public - named)}"
    # Every function and class of the stub has a docstring.
    for n in stub.body:
        if isinstance(n, (ast.FunctionDef, ast.ClassDef)):
            assert ast.get_docstring(n), f"_native.pyi: {n.name} has no docstring"
    scene = next(n for n in stub.body if isinstance(n, ast.ClassDef) and n.name == "FluxScene")
    methods = {m.name for m in scene.body if isinstance(m, ast.FunctionDef)}
    assert {m for m in dir(_native.FluxScene) if not m.startswith("_")} <= methods


def test_every_public_name_has_a_docstring():
    for name in coincide.__all__:
        obj = getattr(coincide, name)
        if callable(obj) or isinstance(obj, type(coincide)):
            assert obj.__doc__, f"coincide.{name} has no docstring"
    for name in coincide.study.__all__:
        assert getattr(coincide.study, name).__doc__, f"coincide.study.{name}"


def test_the_readmes_first_use_line_works():
    import subprocess
    import sys

    line = "import coincide; print(coincide.init(rig='sim').final_pose)"
    p = subprocess.run([sys.executable, "-c", line], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("Pose(waist_deg=")


def test_the_example_runs(root, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "reflectivity.png"
    p = subprocess.run(
        [sys.executable, str(root / "examples" / "python" / "reflectivity_study.py"), "--quick", "--out", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    assert "paper reflectance:" in p.stdout and "ink reflectance:" in p.stdout
    # The optional steps ran, or said why not.
    assert (f"wrote {out}" in p.stdout and out.stat().st_size > 0) or "matplotlib is not installed" in p.stdout
    assert "trigger height minimising" in p.stdout or "scipy is not installed" in p.stdout
