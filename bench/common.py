"""What the benchmarks share: a module as it was at an earlier git revision."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def module_at(rev: str, path: str):
    """The module ``path`` (e.g. ``anicov/geometry/general.py``) as it is in git revision
    ``rev``, imported beside the current one: it is named ``<package>._<stem>_before``, so
    its relative imports resolve to the current package."""
    source = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, capture_output=True,
                            text=True, check=True).stdout
    package, stem = path.removesuffix(".py").replace("/", ".").rsplit(".", 1)
    copy = Path(tempfile.mkdtemp()) / f"{stem}_before.py"
    copy.write_text(source)
    name = f"{package}._{stem}_before"
    spec = importlib.util.spec_from_file_location(name, copy)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
