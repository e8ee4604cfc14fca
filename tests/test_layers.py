"""The package layering of docs/architecture.md, read from the source's import statements (ast, so imports
inside functions count too): the analysis core knows nothing of the rest, the file formats and the live
stream code know only the core and each other (no server parts), and only the server's entry points know the
API package."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "backend" / "throwlab"

#: package → the throwlab packages it may import (besides itself)
ALLOWED = {
    "motion": set(),
    "formats": {"motion", "live"},
    "live": {"motion", "formats"},
}
#: who may import the API package (the FastAPI app): the server's command only
API_IMPORTERS = {"api", "cli_server"}


def _imports() -> dict[str, dict[str, list[str]]]:
    """top-level package or module of throwlab → {imported throwlab package: [importing file:line, …]}."""
    out: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).with_suffix("").parts
        here = rel[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level:  # relative: resolve against the file's package
                    base = ("throwlab", *rel[:-1])[:len(rel) + 1 - node.level]
                    module = ".".join((*base, *([node.module] if node.module else [])))
                else:
                    module = node.module or ""
                # "from throwlab import api" / "from .. import services" name packages in the imported names
                names = [f"{module}.{a.name}" for a in node.names] if module == "throwlab" else [module]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                parts = name.split(".")
                if parts[0] == "throwlab" and len(parts) > 1 and parts[1] != here:
                    out[here][parts[1]].append(f"{path.relative_to(PACKAGE)}:{node.lineno}")
    return out


def test_the_analysis_core_formats_and_live_code_import_no_server_parts():
    imports = _imports()
    assert imports["api"]["services"] and imports["formats"]["motion"]  # the scan does see imports
    assert all((PACKAGE / package).is_dir() for package in ALLOWED)
    for package, allowed in ALLOWED.items():
        extra = {dep: where for dep, where in imports.get(package, {}).items() if dep not in allowed}
        assert not extra, f"throwlab.{package} may import only {sorted(allowed) or 'nothing else'}: {extra}"


def test_the_scan_sees_every_form_of_import(tmp_path, monkeypatch):
    """``import throwlab.api``, ``from throwlab import api``, ``from .. import api`` and ``from ..api import x``
    all count as importing the API package."""
    pkg = tmp_path / "throwlab"
    (pkg / "live").mkdir(parents=True)
    forms = ["import throwlab.api.main", "from throwlab import api", "from .. import api", "from ..api import x",
             "def f():\n    from throwlab.api import live_hub"]
    for k, form in enumerate(forms):
        (pkg / "live" / f"m{k}.py").write_text(form + "\n")
    monkeypatch.setattr(__import__(__name__, fromlist=["PACKAGE"]), "PACKAGE", pkg)
    assert sorted(_imports()["live"]["api"]) == sorted(f"live/m{k}.py:{1 + (k == 4)}" for k in range(len(forms)))


def test_only_the_server_entry_points_import_the_api_package():
    imports = _imports()
    users = {pkg: deps["api"] for pkg, deps in imports.items() if "api" in deps and pkg not in API_IMPORTERS}
    assert not users, f"the API package is the top layer; imported by {users}"
