"""The package import contracts ([tool.importlinter] in pyproject.toml) hold, and they do catch violations.

``lint-imports`` runs in a subprocess with the tree under test as working directory and first entry of
PYTHONPATH: import-linter locates packages through ``sys.path``, so an in-process run would analyse whichever
copy of ``link`` was imported first.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

pytest.importorskip("importlinter", reason="the lint extra is not installed: pip install -e '.[lint]'")

pytestmark = pytest.mark.timeout(60)

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("autopilot", "link", "sitl", "tests")


def _lint_imports_command() -> list[str]:
    beside_python = Path(sys.executable).with_name("lint-imports")
    if beside_python.exists():
        return [str(beside_python)]
    found = shutil.which("lint-imports")
    if found is None:
        pytest.skip("lint-imports is not on PATH")
    return [found]


def _lint_imports(root: Path) -> subprocess.CompletedProcess[str]:
    python_path = [str(root), *filter(None, [os.environ.get("PYTHONPATH")])]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(python_path)}
    return subprocess.run(
        [*_lint_imports_command(), "--no-cache"],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def _contract_names() -> dict[str, str]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    return {contract["id"]: contract["name"] for contract in config["contracts"]}


def _copy_python_tree(destination: Path) -> None:
    """The packages' Python files and pyproject.toml: enough for import-linter, small enough to copy fast."""

    def not_python(directory: str, names: list[str]) -> set[str]:
        return {
            name
            for name in names
            if name == "__pycache__" or (not name.endswith(".py") and not (Path(directory) / name).is_dir())
        }

    shutil.copy2(ROOT / "pyproject.toml", destination / "pyproject.toml")
    for package in PACKAGES:
        shutil.copytree(ROOT / package, destination / package, ignore=not_python)


def _append(path: Path, line: str) -> None:
    with path.open("a") as file:
        file.write(f"\n{line}\n")


def test_every_contract_is_kept_by_the_tree() -> None:
    result = _lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr


def test_planted_violations_break_their_contracts(tmp_path: Path) -> None:
    _copy_python_tree(tmp_path)
    names = _contract_names()
    # link must import nothing of ours.
    _append(tmp_path / "link" / "errors.py", "import sitl  # planted")
    # autopilot.control must import nothing of ours outside itself, not even an autopilot module added later.
    (tmp_path / "autopilot" / "planted_module.py").write_text('"""Added after the contracts."""\n')
    _append(tmp_path / "autopilot" / "control" / "__init__.py", "import autopilot.planted_module  # planted")
    # sitl may import autopilot.control only: a new autopilot module is forbidden without touching the contract.
    _append(tmp_path / "sitl" / "clock.py", "import autopilot.planted_module  # planted")
    _append(tmp_path / "sitl" / "clock.py", "import autopilot.control  # allowed")
    # Nothing imports tests.
    (tmp_path / "tests" / "planted_helpers.py").write_text('"""A test helper."""\n')
    _append(tmp_path / "autopilot" / "cli.py", "import tests.planted_helpers  # planted")

    result = _lint_imports(tmp_path)
    output = result.stdout + result.stderr

    assert result.returncode != 0, output
    for contract_id in ("link-standalone", "control-pure", "sitl-only-control", "no-tests"):
        assert f"{names[contract_id]} BROKEN" in output, (contract_id, output)
    assert "link is not allowed to import sitl" in output
    assert "link.errors -> sitl" in output
    assert "autopilot.control is not allowed to import autopilot.planted_module" in output
    assert "sitl is not allowed to import autopilot.planted_module" in output
    assert "sitl.clock -> autopilot.planted_module" in output
    # sitl's one allowed autopilot import is no violation.  (Chains that reach autopilot.control through a
    # forbidden module, e.g. sitl -> autopilot.mission -> autopilot.control, are reported, and rightly so.)
    assert "sitl.clock -> autopilot.control" not in output
    assert "autopilot is not allowed to import tests" in output
