"""numba's cache never runs stale code: editing a compiled callee in another module compiles the
caller again (pmarm._numba_cache). numba on its own keys a cached function on its own file, so a
caller cached with the old callee compiled in would run the old code."""

from __future__ import annotations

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
saturation(np.array([0.0, 100.0, 100.0]), np.array([0.0, 0.2, 0.2]), 1, True, pma, sat)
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
