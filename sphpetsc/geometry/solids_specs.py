"""3D domains from one-line specs, as ``--domain`` will take them.

================================  ==========================================
``box:x0,y0,z0,x1,y1,z1``         :class:`~sphpetsc.geometry.solids.Box`
``ball:cx,cy,cz,r``               :class:`~sphpetsc.geometry.solids.Ball`
``shell:cx,cy,cz,r0,r1``          :class:`~sphpetsc.geometry.solids.Shell`
``cylinder:cx,cy,r,z0,z1``        :class:`~sphpetsc.geometry.solids.Cylinder` (axis z)
``mesh:FILE``                     :class:`~sphpetsc.geometry.surface.SurfaceMesh` from an
                                  STL, OBJ or gmsh ``.msh`` surface (meshio)
================================  ==========================================

Every bad spec is one ``ValueError`` line: an unknown kind, the wrong number of values,
a value that is not a finite number, a box of zero volume, radii out of order, and for a
mesh an unreadable, open or self-intersecting surface (a surface whose normals point
inward is repaired, with a warning that says so).
"""

from __future__ import annotations

from sphpetsc.geometry.solids import Ball, Box, Cylinder, Shell
from sphpetsc.geometry.solids_core import Solid

__all__ = ["SOLID_SPECS", "is_solid_spec", "solid_from_spec"]

#: The parameters of each numeric spec, in order.
SOLID_SPECS: dict[str, tuple[type, tuple[str, ...]]] = {
    "box": (Box, ("x0", "y0", "z0", "x1", "y1", "z1")),
    "ball": (Ball, ("cx", "cy", "cz", "r")),
    "shell": (Shell, ("cx", "cy", "cz", "r0", "r1")),
    "cylinder": (Cylinder, ("cx", "cy", "r", "z0", "z1")),
}


def is_solid_spec(spec: str) -> bool:
    """Whether ``spec`` names a 3D domain (``box:``, ``ball:``, ``shell:``,
    ``cylinder:`` or ``mesh:``), so that a 2D parser can hand it over."""
    kind = spec.split(":", 1)[0].strip().lower() if isinstance(spec, str) else ""
    return kind in SOLID_SPECS or kind == "mesh"


def _number(kind: str, name: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{kind}: {name} = {text.strip()!r} is not a number") from None
    return value


def solid_from_spec(spec: str, check_intersections: bool = True) -> Solid:
    """The 3D domain a spec names (module docstring).

    Parameters
    ----------
    spec : str
    check_intersections : bool
        For ``mesh:``, run the self-intersection test (on by default).

    Raises
    ------
    ValueError
        One line saying what is wrong.

    Examples
    --------
    >>> solid_from_spec("box:0,0,0,2,1,1").volume
    2.0
    >>> solid_from_spec("ball:0,0,0,1,2")
    Traceback (most recent call last):
    ...
    ValueError: ball needs 4 values cx,cy,cz,r, got 5: '0,0,0,1,2'
    """
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError(f"a 3D domain spec is KIND:VALUES (box:x0,y0,z0,x1,y1,z1, "
                         f"ball:cx,cy,cz,r, shell:cx,cy,cz,r0,r1, cylinder:cx,cy,r,z0,z1 or "
                         f"mesh:FILE), got {spec!r}")
    kind, rest = spec.split(":", 1)
    kind = kind.strip().lower()
    if kind == "mesh":
        from sphpetsc.geometry.surface import read_surface

        if not rest.strip():
            raise ValueError("mesh: needs a file name, as in mesh:part.stl")
        return read_surface(rest.strip(), check_intersections=check_intersections)
    if kind not in SOLID_SPECS:
        raise ValueError(f"unknown 3D domain {kind!r}; use one of "
                         f"{', '.join(sorted(SOLID_SPECS))} or mesh")
    cls, names = SOLID_SPECS[kind]
    values = [v for v in rest.split(",")]
    if len(values) != len(names) or any(not v.strip() for v in values):
        raise ValueError(f"{kind} needs {len(names)} values {','.join(names)}, got "
                         f"{len([v for v in values if v.strip()])}: {rest!r}")
    return cls(**{n: _number(kind, n, v) for n, v in zip(names, values)})
