"""The ``.pvd`` time-series writer (sphpetsc.io.pvd): entries, relative names, bad input."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sphpetsc.io.pvd import read_collection, write_collection
from sphpetsc.io.vtu import read_solution, write_solution


def test_collection_lists_each_time_and_file(tmp_path):
    files = []
    for step, t in enumerate((0.0, 0.1, 0.25)):
        pts = np.array([[0.0, 0.0], [1.0, 0.5]])
        files.append(write_solution(tmp_path / f"heat_{step:04d}.pvtu", pts,
                                    {"u": np.full(2, t)}))
    out = write_collection(tmp_path / "heat.pvd", [(t, f) for t, f in
                                                   zip((0.0, 0.1, 0.25), files)])
    root = ET.parse(out).getroot()
    assert root.get("type") == "Collection"
    sets = root.findall("Collection/DataSet")
    # names relative to the collection's folder: the folder can be moved
    assert [d.get("file") for d in sets] == [f"heat_{s:04d}.pvtu" for s in range(3)]
    back = read_collection(out)
    assert [t for t, _ in back] == [0.0, 0.1, 0.25]
    for t, f in back:
        _, data = read_solution(f)
        assert data["u"] == pytest.approx([t, t])


def test_subfolder_names_stay_relative(tmp_path):
    (tmp_path / "steps").mkdir()
    out = write_collection(tmp_path / "series.pvd", [(1.0, tmp_path / "steps" / "a.vtu")])
    assert ET.parse(out).getroot().find("Collection/DataSet").get("file") == "steps/a.vtu"


@pytest.mark.parametrize("name,entries", [
    ("series.vtu", [(0.0, "a.vtu")]),
    ("series.pvd", [(0.1, "a.vtu"), (0.1, "b.vtu")]),
    ("series.pvd", [(float("nan"), "a.vtu")]),
])
def test_bad_input_writes_nothing(tmp_path, name, entries):
    with pytest.raises(ValueError, match="write_collection"):
        write_collection(tmp_path / name, entries)
    assert list(tmp_path.iterdir()) == []
