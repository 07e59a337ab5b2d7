"""Every script in examples/ runs on 1 and on 2 ranks (DOLFINx's demo runner, our way):
the numbers it prints are checked, and they agree between the rank counts."""

from __future__ import annotations

import re

import pytest
from conftest import ROOT, run_mpi

EXAMPLES = ROOT / "examples"

#: per example: a check of its printed numbers (a dict of name → value)
CHECKS = {
    # the default scheme (lsq4p): 1.07e-7 and 32 iterations measured on 40,000 particles
    "unit_square.py": lambda v: v["delta"] < 2e-7 and v["iterations"] <= 40,
    "rectangle_problem.py": lambda v: v["delta"] < 1e-6 and v["l2_error"] < 5e-6,
    # 1.4e-10 measured (lsq4p with 45 neighbours and the local h, 20,000 particles)
    "petsc_options.py": lambda v: (v["gmres_delta"] < 5e-10
                                   and abs(v["bcgs_delta"] / v["gmres_delta"] - 1) < 0.05
                                   and v["options_left"] == "[]"),
    "several_sources.py": lambda v: all(v[f"k{k}_delta"] < 2e-5 for k in range(3)),
    "own_particles.py": lambda v: v["particles"] > 20_000 and v["delta"] < 1e-5,
    # 3.79e-6 measured (the CLI on the same files)
    "plate_mesh.py": lambda v: v["loops"] == 3 and v["particles"] == 20_000
    and v["delta"] < 1e-5,
    # Crank-Nicolson, 3,000 particles, 10 steps: 4.04e-5 on 1 and 2 ranks (20 steps:
    # 1.01e-5, order 2 in dt); backward Euler in its place gives 2.5e-3
    "heat.py": lambda v: v["heat_error"] < 1e-4 and v["particles"] > 2_000,
}

#: per example: its arguments (default: the output folder)
ARGS = {"heat.py": lambda out: ["--particles", "3000", "--steps", "10", "--output", out]}


def _values(stdout: str) -> dict:
    """``name value`` pairs of the printed lines (``k 1 delta 3e-6`` → ``k1_delta``)."""
    out: dict = {}
    for line in stdout.splitlines():
        m = re.fullmatch(r"k (\d+) delta (\S+) iterations (\d+)", line.strip())
        if m:
            out[f"k{m[1]}_delta"] = float(m[2])
            out[f"k{m[1]}_iterations"] = int(m[3])
            continue
        m = re.fullmatch(r"(gmres|bcgs) iterations (\d+) delta (\S+)", line.strip())
        if m:
            out[f"{m[1]}_iterations"], out[f"{m[1]}_delta"] = int(m[2]), float(m[3])
            continue
        m = re.fullmatch(r"heat: error (\S+) step/solve (\S+)", line.strip())
        if m:
            out["heat_error"], out["heat_step_solve"] = float(m[1]), float(m[2])
            continue
        m = re.fullmatch(r"(options left|delta|l2_error|iterations|output|particles|loops) (.+)",
                         line.strip())
        if m:
            key, val = m[1].replace(" ", "_"), m[2]
            out[key] = val if key in ("output", "options_left") else float(val)
    return out


def test_every_example_is_checked():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(CHECKS)


@pytest.mark.slow
@pytest.mark.mpi
@pytest.mark.parametrize("name", sorted(CHECKS))
def test_example(name, tmp_path):
    runs = {}
    for n in (1, 2):
        out = f"{tmp_path}/out{n}/"
        args = ARGS[name](out) if name in ARGS else [out]
        proc = run_mpi(n, ["-m", "mpi4py", str(EXAMPLES / name), *args], timeout=240,
                       cwd=tmp_path)
        runs[n] = _values(proc.stdout)
        assert CHECKS[name](runs[n]), (n, proc.stdout)
    for key, v1 in runs[1].items():  # the same numbers on 1 and 2 ranks, as printed
        if ("delta" in key or "error" in key) and "bcgs" not in key:  # bcgs: its own path
            # abs: δ of u4 is 1.4e-10 here, and 1 and 2 ranks' AMG (hence GMRES at rtol
            # 1e-12) differ by ~1e-12 in it (1.404e-10 against 1.415e-10 seen)
            assert runs[2][key] == pytest.approx(v1, rel=2e-3, abs=5e-12), key
    if name == "heat.py":  # a time series: t = 0 and every 10th step
        from sphpetsc.io.pvd import read_collection

        series = read_collection(runs[2]["output"])
        assert [t for t, _ in series] == pytest.approx([0.0, 0.5])
        assert all(f.suffix == ".pvtu" and f.exists() for _, f in series)
    elif "output" in runs[2]:
        from sphpetsc.io.output import read_solution

        pts, data = read_solution(runs[2]["output"])
        assert len(pts) == len(data["u"]) > 40_000
