"""Sphinx configuration of the HTML site; ``scripts/docs`` builds it.

The site reads the numpydoc docstrings (API reference: ``sphpetsc.api`` and every
subpackage, walked), the literate ``examples/*.py`` (a gallery that shows them, without
running them: they need MPI), and ``docs/`` as it is (MyST Markdown): the guide
(``docs/guide/``), the method (``docs/method/``) and one folder per study
(``docs/results/<study>/``).

``scripts/docs`` copies ``docs/`` to ``build/docs/src`` and builds from that copy with this
file as the configuration (``sphinx-build -c docs``): the pages this file generates (the
API pages, the gallery, the results index) are written into the copy, never into ``docs/``.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import inspect
import pkgutil
import re
import shutil
from pathlib import Path

import sphpetsc  # installed editable (scripts/setup): no sys.path entry needed

ROOT = Path(__file__).resolve().parent.parent

project = "sphpetsc"
author = "the sphpetsc authors"
copyright = "the sphpetsc authors, MIT licence"
release = version = sphpetsc.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
html_theme = "alabaster"
html_title = f"sphpetsc {release}"
html_theme_options = {"description": "MPI-parallel meshfree Poisson solver", "fixed_sidebar": True}
html_sidebars = {"**": ["about.html", "navigation.html", "relations.html", "searchbox.html"]}
html_copy_source = False
html_show_sourcelink = False

# --- API reference -------------------------------------------------------------------
autosummary_generate = True
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types
autodoc_default_options = {"members": True, "show-inheritance": True}
# numpydoc: the docstrings are read, not validated (issue 18's refactor will tidy them);
# its class-member tables would ask autosummary for a stub page per method
numpydoc_validation_checks: set[str] = set()
numpydoc_show_class_members = False
numpydoc_xref_param_type = False
# unresolved references (types in signatures, names in prose) are not errors
nitpicky = False

# --- Markdown pages (results, method) ------------------------------------------------
myst_heading_anchors = 4
myst_enable_extensions = ["colon_fence"]
suppress_warnings = [
    # a page may link to a results page that its study has not written yet
    "myst.xref_missing",
    # results pages whose headings skip a level (targets.md starts at ###, under the # that
    # the site adds); they are read on their own too
    "myst.header",
]

# The API reference: ``sphpetsc.api`` (the pipeline), then every subpackage of sphpetsc
# (geometry, particles, fit, discretisation, parallel, petsc, io, ...) with its modules,
# walked, so that a module appears as it lands, but the command line's and the studies'
# (their manual is --help).
MODULES = ["sphpetsc.api", "sphpetsc.exceptions", "sphpetsc.collective"]
NOT_DOCUMENTED = {"sphpetsc.studies", "sphpetsc.cli"}


def _write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` only if it changed (Sphinx re-reads what is newer)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def _heading(title: str, char: str = "=") -> str:
    return f"{title}\n{char * max(len(title), 3)}\n"


def _importable(name: str) -> bool:
    """Whether module ``name`` exists (the refactor may move it into a subpackage)."""
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False


def _public(name: str) -> bool:
    return not any(part.startswith("_") for part in name.split("."))


def _modules() -> list[str]:
    names = [m for m in MODULES if _importable(m)]
    packages = [
        info.name
        for info in pkgutil.iter_modules(sphpetsc.__path__, prefix="sphpetsc.")
        if info.ispkg and _public(info.name) and info.name not in NOT_DOCUMENTED
    ]
    for pkg in sorted(packages):
        names.append(pkg)
        path = importlib.import_module(pkg).__path__
        names += [i.name for i in pkgutil.walk_packages(path, prefix=pkg + ".") if _public(i.name)]
    return list(dict.fromkeys(names))  # a module of MODULES may become a subpackage


def _module_table(names: list[str]) -> str:
    """A table of modules with their first docstring line, and their pages in the toctree."""
    rows = "\n".join(f"   {m}" for m in names)
    pages = "\n".join(f"   {m}" for m in names)
    return (
        f".. autosummary::\n   :nosignatures:\n\n{rows}\n\n"
        f".. toctree::\n   :hidden:\n\n{pages}\n\n"
    )


def _api_pages(src: Path) -> None:
    mods = _modules()
    surface = "\n".join(f"   {name}" for name in sphpetsc.__all__)
    index = (
        _heading("API reference")
        + "\nThe pipeline: particles → :func:`sphpetsc.assemble` → :class:`sphpetsc.LinearSystem`"
        " → ``.solve()`` → :class:`sphpetsc.Solution` → :func:`sphpetsc.write`, or"
        " :func:`sphpetsc.solve` in one call.\n\n"
        + _heading("The public surface: ``sphpetsc``", "-")
        + "\nEvery name of ``sphpetsc.__all__``, one page each.\n\n"
        ".. currentmodule:: sphpetsc\n\n"
        ".. autosummary::\n   :toctree: generated\n   :nosignatures:\n\n"
        f"{surface}\n\n"
        ".. currentmodule:: None\n\n"
        + _heading("Subpackages and modules", "-")
        + "\nOne subpackage per concept, in the order data flows: geometry, particles,"
        " neighbours, fit, discretisation, then the parallel and PETSc layers and the"
        " pipeline above them.\n\n"
        + _module_table(mods)
    )
    _write(src / "api" / "index.rst", index)
    for m in mods:
        _write(
            src / "api" / f"{m}.rst",
            # what the module defines, not what it re-exports (a subpackage's __init__, a
            # module kept as a re-export while its callers move): one description per object
            _heading(f"``{m}``") + f"\n.. automodule:: {m}\n   :members:\n"
            "   :show-inheritance:\n   :ignore-module-all:\n",
        )


def _gallery(src: Path) -> None:
    entries = []
    for py in sorted((ROOT / "examples").glob("*.py")):
        code = py.read_text(encoding="utf-8")
        tree = ast.parse(code)
        doc = ast.get_docstring(tree) or ""
        # the code starts after the module docstring and the blank lines after it
        lines = code.splitlines()
        start = tree.body[0].end_lineno + 1 if doc else 1
        while start <= len(lines) and not lines[start - 1].strip():
            start += 1
        summary = doc.split("\n", 1)[0] if doc else py.stem
        shutil.copy2(py, src / "examples" / py.name)
        body = "\n".join(_escape_bars(doc.split("\n")[1:])).strip()
        page = (
            _heading(f"``{py.name}``")
            + f"\n*{summary}*\n\n{body}\n\n"
            + f"The script (:download:`{py.name} <{py.name}>`):\n\n"
            + f".. literalinclude:: {py.name}\n   :language: python\n"
            + f"   :lines: {start}-\n   :lineno-start: {start}\n"
        )
        _write(src / "examples" / f"{py.stem}.rst", page)
        entries.append((py.stem, summary))
    index = (
        _heading("Examples")
        + "\nLiterate scripts of ``examples/``: each says what it shows, then its code. They"
        " run under MPI, e.g. ``mpiexec -n 2 python -m mpi4py examples/unit_square.py``"
        " (``tests/test_examples.py`` runs them); the site shows them without running them.\n\n"
        + "\n".join(f"* :doc:`{stem}`: {summary}" for stem, summary in entries)
        + "\n\n.. toctree::\n   :hidden:\n\n"
        + "\n".join(f"   {stem}" for stem, _ in entries)
        + "\n"
    )
    _write(src / "examples" / "index.rst", index)


def _headings(text: str):
    """(level, title) of the Markdown headings of ``text``, outside fenced code."""
    fence = None
    for line in text.splitlines():
        m = re.match(r"\s*(```+|~~~+)", line)
        if m:
            fence = None if fence and m.group(1).startswith(fence) else fence or m.group(1)
            continue
        m = re.match(r"(#{1,6})\s+(.*\S)", line) if fence is None else None
        if m:
            yield len(m.group(1)), re.sub(r"[`*]", "", m.group(2))


def _title(md: Path) -> str:
    return next((t for _, t in _headings(md.read_text(encoding="utf-8"))), md.stem)


def _is_result(doc: str) -> bool:
    return doc.startswith("results/")


def _results(src: Path) -> None:
    """``results.rst``: every page under ``docs/results/``, one section per study folder."""
    pages = sorted(
        p.relative_to(src).with_suffix("").as_posix() for p in (src / "results").rglob("*.md")
    )
    lines = [
        _heading("Results"),
        "One folder per study under ``docs/results/``, holding its pages and its data, as the"
        " study wrote them; each page says which command makes it.\n",
    ]
    studies = sorted({p.split("/")[1] for p in pages})
    for study in studies:
        mine = [p for p in pages if p.split("/")[1] == study]
        # the study's own page first (results/bench/bench.md), then the others
        mine.sort(key=lambda p: (Path(p).name != study, p))
        lines += [".. toctree::", "   :maxdepth: 1", f"   :caption: {study}", ""]
        for p in mine:
            title = _title(src / f"{p}.md")
            lines.append(f"   {p}.md <{p}>" if title == Path(p).name else f"   {title} <{p}>")
        lines.append("")
    _write(src / "results.rst", "\n".join(lines) + "\n")


def _generate(app, config=None) -> None:
    src = Path(app.srcdir)
    if src.resolve() == (ROOT / "docs").resolve():
        from sphinx.errors import ConfigError

        raise ConfigError("build the site with scripts/docs: it builds from a copy of docs/")
    (src / "examples").mkdir(exist_ok=True)
    _api_pages(src)
    _gallery(src)
    _results(src)


# --- docstrings written for the terminal, read as reStructuredText ---------------------
# |x − c|, |D|, |a_im| are absolute values and measures, not substitutions: escape the bars
# outside literals, tables and code blocks.
_SPAN = re.compile(r"(``.*?``|`[^`]*`)")
_BAR = re.compile(r"(?<!\\)\|")


def _escape_bars(lines: list[str]) -> list[str]:
    out, literal, doctest, grid = [], None, False, False
    for line in lines:
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if literal is not None and stripped and indent <= literal:
            literal = None
        if not stripped:
            doctest = False
        elif stripped.startswith(">>>"):
            doctest = True
        # a grid table: from a +---+ border while its lines start with | or +
        grid = bool(re.fullmatch(r"\+[-=+]+", stripped)) or (grid and stripped[:1] in ("|", "+"))
        if literal is not None or doctest or grid or not stripped:
            out.append(line)
        else:
            parts = _SPAN.split(line)
            out.append("".join(p if i % 2 else _BAR.sub(r"\\|", p) for i, p in enumerate(parts)))
        if literal is None and stripped.endswith("::"):
            literal = indent
    return out


# A simple table whose text runs into a column gap is an error; shown as a literal block
# instead (the docstring still reads as written).
_BORDER = re.compile(r"^(\s*)=+( +=+)+\s*$")


def _gaps(border: str) -> list[tuple[int, int]]:
    return [
        (m.start(), m.end())
        for m in re.finditer(r" +", border.rstrip())
        if border[: m.start()].strip()
    ]


def _literal_bad_tables(lines: list[str]) -> list[str]:
    out, i = [], 0
    while i < len(lines):
        m = _BORDER.match(lines[i])
        if not m:
            out.append(lines[i])
            i += 1
            continue
        j, borders = i + 1, [i]
        while j < len(lines) and lines[j].strip() and len(borders) < 3:
            if _BORDER.match(lines[j]):
                borders.append(j)
            j += 1
        end = borders[-1] if len(borders) >= 2 else i
        gaps = _gaps(lines[i])
        bad = any(
            line[a:b].strip()
            for line in lines[i + 1 : end]
            if not _BORDER.match(line)
            for a, b in gaps
        )
        if not bad or end == i:
            out.append(lines[i])
            i += 1
            continue
        pad = m.group(1)
        out += [pad + "::", ""] + [pad + "    " + line[len(pad) :] for line in lines[i : end + 1]]
        if end + 1 < len(lines) and lines[end + 1].strip():
            out.append("")
        i = end + 1
    return out


def _docstring(app, what, name, obj, options, lines) -> None:
    if what in ("data", "attribute") and not callable(obj):
        # a constant without a doc comment: not its type's docstring ("Built-in immutable ...")
        own = inspect.getdoc(type(obj)) or ""
        if "\n".join(lines).strip() == own.strip():
            lines[:] = []
            return
    lines[:] = _escape_bars(_literal_bad_tables(lines))


def _titled(app, docname, source) -> None:
    """A results page without a # heading gets its file name as one: the site's title of the
    page, above the page's own headings."""
    if not _is_result(docname):
        return
    path = Path(app.srcdir) / f"{docname}.md"
    if path.exists() and not any(level == 1 for level, _ in _headings(source[0])):
        source[0] = f"# {Path(docname).name}.md\n\n" + source[0]


def _skip_foreign(app, what, name, obj, skip, options):
    """A module page documents sphpetsc's own objects, never one imported from a library
    (scipy's cKDTree passes autodoc's own check and fails to format)."""
    if what == "module" and not skip:
        owner = getattr(obj, "__module__", None)
        if isinstance(owner, str) and not owner.startswith("sphpetsc"):
            return True
    return None


def setup(app):
    app.connect("autodoc-skip-member", _skip_foreign)
    # the generated pages exist before Sphinx looks for its sources
    app.connect("config-inited", _generate)
    # before numpydoc turns the sections into reStructuredText
    app.connect("autodoc-process-docstring", _docstring, priority=100)
    app.connect("source-read", _titled)
    return {"parallel_read_safe": True}
