"""The package's shape, read from its source (:mod:`sphpetsc.studies.architecture`):
subpackages by concept, no import cycles, no private name used outside its module, no
module over 600 lines, MPI and PETSc only in their layers; and the numerical core runs
with petsc4py and mpi4py blocked."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from sphpetsc.studies.architecture import read_graph

PACKAGE = Path(__file__).resolve().parents[1] / "sphpetsc"
GRAPH = read_graph(PACKAGE)


def test_at_least_five_subpackages_by_concept():
    names = {s.split(".")[1] for s in GRAPH.subpackages}
    assert {"geometry", "particles", "fit", "discretisation", "parallel", "petsc",
            "io"} <= names


def test_no_import_cycles():
    assert GRAPH.cycles() == []


def test_no_private_name_is_used_outside_its_module():
    assert GRAPH.private == []


def test_no_module_over_600_lines():
    assert {m: n for m, n in GRAPH.lines.items() if n > 600} == {}


def test_mpi_and_petsc_only_in_their_layers():
    assert GRAPH.layer_violations() == []


def test_the_graph_sees_a_cycle_and_a_private_import(tmp_path):
    """The check itself can fail: a two-module cycle and a private import are found."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from pkg.b import _hidden\n")
    (pkg / "b.py").write_text("def f():\n    from pkg import a\n_hidden = 1\n")
    (pkg / "c.py").write_text("from mpi4py import MPI\n" + "x = 1\n" * 601)
    g = read_graph(pkg)
    assert g.cycles() == [["pkg.a", "pkg.b"]]
    assert g.private == [("pkg.a", "pkg.b", "_hidden")]
    assert g.layer_violations() == [("pkg.c", "mpi4py")]
    assert g.lines["pkg.c"] == 602


BLOCKED = """
import sys
sys.modules["petsc4py"] = None
sys.modules["mpi4py"] = None
from sphpetsc import UnitSquare, generate, get_problem, get_scheme, solve_serial
sol = solve_serial(generate(UnitSquare(), 3000, "halton"), get_problem("u3"),
                   get_scheme("lsq4p"), workers=1)
assert sol.delta < 2e-5, sol.delta
bad = sorted(m for m, v in sys.modules.items()
             if v is not None and m.startswith(("petsc4py", "mpi4py")))
print("delta", sol.delta, "loaded", bad)
"""


def test_numerical_core_runs_with_petsc4py_and_mpi4py_blocked():
    out = subprocess.run([sys.executable, "-c", BLOCKED], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "loaded []" in out.stdout
