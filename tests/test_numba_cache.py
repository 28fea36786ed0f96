"""numba's cache never runs stale code: editing a compiled callee in another module compiles the
caller again (pmarm._numba_cache). numba on its own keys a cached function on its own file, so a
caller cached with the old callee compiled in would run the old code."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pmarm

# saturation (control/_kernels.py) calls _force_law (actuators.py), compiled in; stats say
# whether this process loaded it from the cache or compiled it
CODE = """
import numpy as np
from pmarm.actuators import ExtensorMcKibben
from pmarm.control._kernels import saturation
pma = ExtensorMcKibben().kernel_params()
sat = np.zeros(3)
saturation(np.array([0.0, 100.0, 100.0]), np.array([0.0, 0.2, 0.2]), 1, True, pma,
           np.zeros(0), sat)
print(sat[1], saturation.stats.cache_hits.most_common(1) != [], flush=True)
"""


def _run(root: Path) -> tuple[float, bool]:
    out = subprocess.run([sys.executable, "-c", CODE], cwd=root, capture_output=True, text=True,
                         env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"}, timeout=600)
    assert out.returncode == 0, out.stderr
    value, hit = out.stdout.split()
    return float(value), hit == "True"


def test_editing_a_callee_in_another_module_compiles_the_caller_again(tmp_path):
    src = Path(pmarm.__file__).parent
    root = tmp_path / "src"
    shutil.copytree(src, root / "pmarm", ignore=shutil.ignore_patterns("__pycache__"))
    assert _run(root) == (0.0, False)  # 100 N at 0.2 m is within the PMA's forces; compiled
    assert _run(root) == (0.0, True)  # loaded from the cache
    path = root / "pmarm" / "actuators.py"
    text = path.read_text()
    old = "    return p * (m.c * (m.b2 - 3.0 * a * a)) - m.kr * (l - m.lr)\n"
    assert text.count(old) == 1
    # the PMA now makes no force: 100 N is above what it can make at p_max
    path.write_text(text.replace(old, "    return 0.0 * p * (m.c * (m.b2 - 3.0 * a * a))\n"))
    assert _run(root) == (1.0, False)  # the new callee, compiled again
    assert _run(root) == (1.0, True)


# Every module with compiled code imports pmarm._numba_cache itself, before numba's decorators
# run: ``import pmarm`` imports nothing else (pmarm/__init__.py), so a module that relied on
# another one importing it first would cache under numba's own per-file stamp, stale after an
# edit of a callee elsewhere.

#: the names through which a module uses numba's compiling decorators
_NUMBA_NAMES = {"njit", "jit", "vectorize", "guvectorize", "cfunc", "stencil", "numba"}


def _imported(node: ast.stmt, module: str) -> set[str]:
    """The absolute names a top-level import statement of ``module`` (dotted) imports."""
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    if not isinstance(node, ast.ImportFrom):
        return set()
    if node.level:
        base = module.split(".")[:-node.level]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    return {target} | {f"{target}.{alias.name}" for alias in node.names}


def cache_import_problem(source: str, module: str) -> str | None:
    """None when ``source`` (the module ``module``) imports ``pmarm._numba_cache`` at module
    level before anything of numba's; else what comes first, in one line."""
    for node in ast.parse(source).body:
        names = _imported(node, module)
        if "pmarm._numba_cache" in names:
            return None
        uses = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
        uses |= {n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute)}
        if any(n == "numba" or n.startswith("numba.") for n in names) or uses & _NUMBA_NAMES:
            return f"line {node.lineno} uses numba before pmarm._numba_cache is imported"
    return "no module-level import of pmarm._numba_cache"


def _module_name(path: Path) -> str:
    from pmarm._numba_cache import PACKAGE

    return ".".join(("pmarm", *path.relative_to(PACKAGE).with_suffix("").parts))


def _compiled_modules() -> list[Path]:
    from pmarm._numba_cache import compiled_modules

    return [p for p in compiled_modules() if p.name != "_numba_cache.py"]


def test_every_module_with_compiled_code_imports_the_cache_first():
    paths = _compiled_modules()
    assert len(paths) >= 9  # the kernels, the stages, the plant, the loops
    problems = {_module_name(p): cache_import_problem(p.read_text(), _module_name(p)) for p in paths}
    assert {m: why for m, why in problems.items() if why is not None} == {}


def test_the_order_check_sees_a_late_or_missing_import():
    """The check above can fail: numba first, or no import of the cache at all."""
    mod = "pmarm.control._kernels"
    good = "from __future__ import annotations\nfrom .. import _numba_cache\nfrom numba import njit\n"
    assert cache_import_problem(good, mod) is None
    assert cache_import_problem("import pmarm._numba_cache\nimport numba\n", mod) is None
    late = "from numba import njit\nfrom .. import _numba_cache\n"
    assert cache_import_problem(late, mod).startswith("line 1 uses numba")
    decorated = "import numba as nb\nfrom .._numba_cache import digest\n"
    assert cache_import_problem(decorated, mod).startswith("line 1 uses numba")
    wrong_level = "from . import _numba_cache\nfrom numba import njit\n"  # pmarm.control._numba_cache
    assert cache_import_problem(wrong_level, mod).startswith("line 2 uses numba")
    assert cache_import_problem("from numba import njit\n", "pmarm.sensors").startswith("line 1")
    assert cache_import_problem("import math\n", "pmarm.sensors") == (
        "no module-level import of pmarm._numba_cache")


# imported alone in a fresh process, a module's cached functions (and those of every pmarm module
# it brought in) use pmarm's locators
ALONE = """
import importlib, sys
from numba.core import caching
from numba.core.dispatcher import Dispatcher
importlib.import_module(sys.argv[1])
bad = []
for name, mod in sorted(sys.modules.items()):
    if name.split(".")[0] != "pmarm":
        continue
    for attr, f in sorted(vars(mod).items()):
        if isinstance(f, Dispatcher) and isinstance(f._cache, caching.FunctionCache) \\
                and f.py_func.__module__ == name:
            where = type(f._cache._impl.locator).__name__
            if not where.startswith("Pmarm"):
                bad.append(f"{name}.{attr}: {where}")
print(caching.CacheImpl._locator_classes[0].__name__)
print("\\n".join(bad) or "ok")
"""


def test_each_module_imported_alone_caches_with_pmarm_locators():
    src = Path(pmarm.__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(src)}
    procs = {}
    for path in _compiled_modules():
        name = _module_name(path)
        procs[name] = subprocess.Popen([sys.executable, "-c", ALONE, name], env=env, text=True,
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    out = {}
    for name, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, f"{name}: {stderr[-2000:]}"
        out[name] = stdout.split()
    assert {name: lines for name, lines in out.items()
            if lines != ["PmarmUserProvidedCacheLocator", "ok"]} == {}
