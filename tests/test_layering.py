"""The layering, on every module: drivesim imports neither agents, scenarios nor the CLI;
agents imports neither drivesim, scenarios nor the CLI; scenarios never imports agents or the
CLI. Checked twice: statically (every import statement, including those inside functions) and
by importing every module of a package in a fresh process. Also: no module over about 400
lines without a reason in its docstring, and the docs link only to files in the repository."""

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FORBIDDEN = {
    "drivesim": {"agents", "scenarios", "drivesim_cli"},
    "agents": {"drivesim", "scenarios", "drivesim_cli"},
    "scenarios": {"agents", "drivesim_cli"},
}
MAX_LINES = 420  # "about 400"
LONG_REASON = "Why this module is long:"


def modules(package: str) -> list[tuple[str, Path]]:
    out = []
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((".".join(parts), path))
    return out


def imported_packages(path: Path) -> set[str]:
    """Top-level names of every absolute import in the file, wherever it is written."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_statement_crosses_a_layer(package):
    bad = {name: sorted(imported_packages(path) & FORBIDDEN[package]) for name, path in modules(package)}
    assert not {k: v for k, v in bad.items() if v}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_importing_every_module_pulls_in_no_forbidden_package(package):
    names = [name for name, _ in modules(package)]
    assert len(names) > 3
    code = f"""
import importlib, json, sys
forbidden = {sorted(FORBIDDEN[package])!r}
found = {{}}
for name in {names!r}:
    importlib.import_module(name)
    bad = sorted(m for m in sys.modules if m.split(".")[0] in forbidden)
    if bad:
        found[name] = bad
        break
print(json.dumps(found))
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {}


def test_no_module_is_long_without_a_reason():
    long = {}
    for package in ("drivesim", "agents", "scenarios", "drivesim_cli"):
        for name, path in modules(package):
            lines = len(path.read_text(encoding="utf-8").splitlines())
            doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
            if lines > MAX_LINES and LONG_REASON not in doc:
                long[name] = lines
    assert not long, f"modules over {MAX_LINES} lines need '{LONG_REASON} ...' in their docstring"


@pytest.mark.parametrize("doc", ["README.md", "docs/architecture.md", "bench/RESULTS.md",
                                 "drivesim_cli/pretrained/README.md"])
def test_docs_link_only_inside_the_repository(doc):
    path = ROOT / doc
    for target in re.findall(r"\]\(([^)#\s]+)", path.read_text(encoding="utf-8")):
        if re.match(r"[a-z]+://", target):
            continue
        resolved = (path.parent / target).resolve()
        assert resolved.is_relative_to(ROOT) and resolved.exists(), f"{doc}: link to {target}"
