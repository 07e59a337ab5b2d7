"""Domains from command-line specs (``--domain disk:0,0,1``): the accepted forms and
:func:`domain_from_spec`."""

from __future__ import annotations

from sphpetsc.geometry.polygon import LShape
from sphpetsc.geometry.protocol import Domain
from sphpetsc.geometry.shapes import Annulus, Disk, Rectangle, UnitSquare
from sphpetsc.geometry.solids_specs import SOLID_SPECS, solid_from_spec

__all__ = ["DOMAIN_SPECS", "domain_from_spec"]

#: The accepted ``--domain`` forms, with an example each.
DOMAIN_SPECS = (
    ("square", "square", "the unit square (default)"),
    ("rectangle:x0,y0,x1,y1", "rectangle:0,0,2,1", "an axis-aligned rectangle"),
    ("disk[:cx,cy,r]", "disk:0,0,1", "a disk (bare: the unit disk)"),
    ("annulus[:cx,cy,r0,r1]", "annulus:0,0,0.3,1", "a ring (bare: 0.5 < r < 1 at 0)"),
    ("lshape", "lshape", "(−1, 1)² minus [0, 1) × (−1, 0]"),
    ("polygon:FILE", "polygon:plate.txt", "x y per line, a blank line between loops"),
    ("mesh:FILE", "mesh:plate.msh", "the boundary of a 2D mesh meshio reads; a closed "
     "surface (.stl, or .obj/.ply/.off/gmsh off the plane z = 0) is a 3D domain"),
    ("box:x0,y0,z0,x1,y1,z1", "box:0,0,0,1,1,1", "an axis-aligned box (3D)"),
    ("ball:cx,cy,cz,r", "ball:0,0,0,1", "a ball (3D)"),
    ("shell:cx,cy,cz,r0,r1", "shell:0,0,0,0.5,1", "a spherical shell (3D)"),
    ("cylinder:cx,cy,r,z0,z1", "cylinder:0,0,1,0,2", "a cylinder along z (3D)"),
)

#: Surface files that are 3D domains whatever they hold (a ``.msh`` is one when its
#: points do not all lie in the plane z = 0).
_SURFACE_SUFFIXES = (".stl", ".obj", ".ply", ".off")


def _spec_error(spec: str, why: str = "") -> ValueError:
    forms = ", ".join(s for s, _, _ in DOMAIN_SPECS)
    return ValueError(f"domain {spec!r}{': ' + why if why else ''}; accepted forms: {forms}")


def domain_from_spec(spec: str) -> Domain:
    """A domain from a command-line spec such as ``disk:0,0,1`` (see :data:`DOMAIN_SPECS`).

    Raises
    ------
    ValueError
        One line naming the spec and the accepted forms; a file that cannot be read gives
        the reader's one-line error.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise _spec_error(str(spec), "empty")
    kind, _, rest = spec.strip().partition(":")
    kind = kind.lower()
    if kind in ("square", "lshape"):
        if rest:
            raise _spec_error(spec, f"{kind} takes no parameters")
        return UnitSquare() if kind == "square" else LShape()
    if kind in SOLID_SPECS or (kind == "mesh" and _is_surface(rest)):
        try:  # the 3D domains: one line from their own parser
            return solid_from_spec(spec.strip())
        except ValueError as exc:
            raise ValueError(f"domain {spec!r}: {exc}") from None
    if kind in ("polygon", "mesh"):
        if not rest:
            raise _spec_error(spec, f"{kind} needs a file name")
        from sphpetsc.geometry import readers  # meshio and the file readers only when asked

        return (readers.read_polygon_file(rest) if kind == "polygon"
                else readers.read_mesh_geometry(rest))
    want = {"rectangle": (4, Rectangle), "disk": (3, Disk), "annulus": (4, Annulus)}
    if kind not in want:
        raise _spec_error(spec, f"unknown kind {kind!r}")
    n, cls = want[kind]
    if not rest:  # the shape's defaults: the unit disk, the annulus 0.5 < r < 1 at 0
        return cls()
    try:
        vals = [float(s) for s in rest.split(",")] if rest else []
    except ValueError:
        raise _spec_error(spec, f"{kind} needs {n} comma-separated numbers") from None
    if len(vals) != n:
        raise _spec_error(spec, f"{kind} needs {n} comma-separated numbers, got {len(vals)}")
    try:
        return cls(*vals)
    except ValueError as exc:
        raise _spec_error(spec, str(exc)) from None


def _is_surface(path: str) -> bool:
    """Whether ``mesh:path`` names a closed surface in 3D: an STL always, another mesh
    format (OBJ, PLY, OFF, gmsh) when its points leave the plane z = 0 (a planar mesh of
    any format is a 2D domain's triangulation)."""
    if not path:
        return False
    low = path.lower()
    if low.endswith(".stl"):
        return True
    if not low.endswith((*_SURFACE_SUFFIXES, ".msh")):
        return False
    try:
        import meshio

        pts = meshio.read(path).points
    except Exception:  # unreadable: the 2D reader says so in one line
        return False
    return pts.ndim == 2 and pts.shape[1] == 3 and bool(abs(pts[:, 2]).max() > 0.0)
