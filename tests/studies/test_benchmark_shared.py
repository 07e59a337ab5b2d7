"""``benchmarks/shared.py``'s older-library copies: the one mechanism behind every
benchmark's ``--before`` (compiled_kernel, profile_stencil, particle_sets) and startup's
exported trees.

Benchmarks are scripts, so each check runs in a child process with ``benchmarks/`` on its
path, as a benchmark would.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _child(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def test_renamed_copy_loads_beside_this_library():
    """A revision exported as ``sphpetsc_before``: none of its files names ``sphpetsc``
    any more, and importing its modules loads no module of this library."""
    proc = _child("""
        import re, sys
        from pathlib import Path
        sys.path.insert(0, "benchmarks")
        from shared import before_library
        d = Path(before_library("HEAD"))
        left = [p.name for p in (d / "sphpetsc_before").rglob("*.py")
                if re.search(r"\\bsphpetsc\\b", p.read_text())]
        assert not left, left
        ours = {m for m in sys.modules if m.split(".")[0] == "sphpetsc"}
        sys.path.insert(0, str(d))
        import sphpetsc_before.api, sphpetsc_before.fit.compiled_rows  # noqa: E401
        new = {m for m in sys.modules if m.split(".")[0] == "sphpetsc"} - ours
        assert not new, sorted(new)
        files = {m.__file__ for k, m in sys.modules.items()
                 if k.startswith("sphpetsc_before") and getattr(m, "__file__", None)}
        assert len(files) > 5 and all(f.startswith(str(d)) for f in files), files
        print("OK", len(files))
    """)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.startswith("OK")


@pytest.mark.parametrize("spec, message", [
    ("no-such-revision-xyz", "neither a folder nor a git revision"),
    ("tests", "that folder has no package"),
])
def test_bad_before_is_one_line(spec, message):
    """A ``--before`` that is neither a revision nor a folder with the package: one line
    naming it and the fix, no traceback."""
    proc = _child(f"""
        import sys
        sys.path.insert(0, "benchmarks")
        from shared import before_library
        before_library({spec!r})
    """)
    assert proc.returncode != 0
    assert message in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
