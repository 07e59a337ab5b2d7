"""The 2D domains under their first address: this module re-exports the names that now live
in :mod:`sphpetsc.geometry.protocol` (the ``Domain`` protocol, tags, ``boundary_info``),
:mod:`sphpetsc.geometry.shapes` (rectangle, disk, annulus), :mod:`sphpetsc.geometry.polygon`
(polygons, the L shape) and :mod:`sphpetsc.geometry.specs`
(``domain_from_spec``). Every caller in the package imports from those modules; this
module stays only until the last callers written against it (the fit and stencil work in
progress) move, and then goes.
"""

from sphpetsc.geometry.polygon import LSHAPE_TAGS, LShape, Polygon, signed_area
from sphpetsc.geometry.protocol import (
    ALL,
    BoundaryInfo,
    Domain,
    boundary_info,
    boundary_tags,
    check_tag_name,
)
from sphpetsc.geometry.shapes import Annulus, Disk, Rectangle, UnitSquare
from sphpetsc.geometry.specs import DOMAIN_SPECS, domain_from_spec

__all__ = ["ALL", "DOMAIN_SPECS", "LSHAPE_TAGS", "Annulus", "BoundaryInfo", "Disk", "Domain",
           "LShape", "Polygon", "Rectangle", "UnitSquare", "boundary_info", "boundary_tags",
           "check_tag_name", "domain_from_spec", "signed_area"]
