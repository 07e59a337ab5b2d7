"""``scripts/docs`` builds the HTML site (Sphinx, warnings as errors) into build/docs/html/.

Installs the ``docs`` extra first if it is missing; skipped, saying why, where it cannot be
installed (no package registry reachable).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

HTML = ROOT / "build" / "docs" / "html"


def _docs_tools() -> str | None:
    """None if Sphinx, numpydoc and MyST import (after installing the extra if needed), else
    why not."""
    probe = [sys.executable, "-c", "import sphinx, numpydoc, myst_parser"]
    if subprocess.run(probe, capture_output=True).returncode == 0:
        return None
    constraints = ROOT / ".venv" / "constraints.txt"  # numpy<2 (Debian's petsc4py)
    pip = subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "-c", str(constraints),
         "-e", f"{ROOT}[docs]"],
        capture_output=True, text=True, timeout=600)
    if pip.returncode != 0 or subprocess.run(probe, capture_output=True).returncode != 0:
        lines = (pip.stderr or pip.stdout).strip().splitlines()
        return "sphinx cannot be installed: " + (lines[-1] if lines else f"pip {pip.returncode}")
    return None


@pytest.mark.slow
def test_scripts_docs_builds_the_site():
    why = _docs_tools()
    if why:
        print(why)
        pytest.skip(why)
    run = subprocess.run([str(ROOT / "scripts" / "docs")], cwd=ROOT, capture_output=True,
                         text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    last = run.stdout.strip().splitlines()[-1]
    index = HTML / "index.html"
    assert last == str(index) and index.is_file(), last
    # the public surface has a page per name; the modules and the results pages are linked
    solve = HTML / "api" / "generated" / "sphpetsc.solve.html"
    assert solve.is_file()
    assert 'id="sphpetsc.solve"' in solve.read_text(encoding="utf-8")
    home = index.read_text(encoding="utf-8")
    for page in ("guide/index.html", "api/index.html", "examples/index.html",
                 "method/method.html", "results.html"):
        assert f'href="{page}' in home, page
    # docs/ as guide, method and results: one folder per study
    results = (HTML / "results.html").read_text(encoding="utf-8")
    for page in ("results/table1/table1.html", "results/bench/bench.html",
                 "results/convergence/convergence.html"):
        assert f'href="{page}' in results, page
    assert (HTML / "guide" / "installation.html").is_file()
    assert (HTML / "method" / "kernels.html").is_file()
    # the gallery, and an API page per subpackage and module
    assert (HTML / "examples" / "unit_square.html").is_file()
    assert (HTML / "api" / "sphpetsc.api.html").is_file()
    assert (HTML / "api" / "sphpetsc.geometry.html").is_file()
    assert (HTML / "api" / "sphpetsc.fit.html").is_file()


def test_no_page_quotes_a_path_of_the_machine_it_was_made_on():
    """docs/ (pages and data) never names a folder of the machine that made it."""
    import re

    bad = re.compile(r"(?<![\w.])(/work/|/tmp/|/root/|/home/|/Users/)")
    found = [f"{p.relative_to(ROOT)}:{i}"
             for p in sorted((ROOT / "docs").rglob("*"))
             if p.is_file() and p.suffix in (".md", ".json", ".csv", ".txt", ".py")
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             if bad.search(line)]
    assert not found, found


#: Pages the site's build writes (docs/conf.py), which a clone does not hold.
_GENERATED = {"results.rst", "index.rst"}


def test_every_relative_link_of_the_pages_resolves():
    """A Markdown link to a file of the checkout (README and every page under docs/) names a
    file that exists, relative to the page: results pages move between study folders, and a
    link written for the old folder reads fine but leads nowhere (MyST does not warn)."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    broken = []
    for page in pages:
        for link in re.findall(r"\]\(([^)\s]+)\)", page.read_text(encoding="utf-8")):
            path = link.split("#")[0]
            if not path or re.match(r"[a-z]+:", link) or Path(path).name in _GENERATED:
                continue
            if not (page.parent / path).exists():
                broken.append(f"{page.relative_to(ROOT)}: {link}")
    assert len(pages) > 40 and not broken, broken
