"""The tether indexes read back with ElementTree and h5py alone (no ParaView), for the tests.

Both DataItem forms that ``tts_petsc.io.xdmf`` writes are resolved here independently of the
writer's code: the ``HDF`` item with ``|start:stride:count:dataspace`` (``tether.xdmf``) and the
``ItemType="HyperSlab"`` item (``tether_xdmf2.xdmf``).
"""
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

INDEX_NAMES = ("tether.xdmf", "tether_xdmf2.xdmf")


@dataclass
class Selection:
    """Rows ``start:start+count`` of ``dataset`` in ``file_name``, as an index names them."""
    file_name: str
    dataset: str
    start: int
    count: int
    dataspace: tuple        # the dataset's shape as the index states it
    dimensions: tuple       # the item's Dimensions
    values: np.ndarray


def _ints(text):
    return tuple(int(v) for v in text.split())


def grids(index_path):
    """The Uniform grids of an index, in order."""
    root = ET.parse(index_path).getroot()
    assert root.get("Version") == "3.0"
    collection = root.find("Domain").find("Grid")
    assert (collection.get("GridType"), collection.get("CollectionType")) == \
        ("Collection", "Temporal")
    return collection.findall("Grid")


def elements(grid):
    """{key: element} of one grid: ``Topology``, ``Geometry`` and each attribute's name."""
    found = {"Topology": grid.find("Topology"), "Geometry": grid.find("Geometry")}
    for attribute in grid.findall("Attribute"):
        assert attribute.get("Name") not in found
        found[attribute.get("Name")] = attribute
    return found


def resolve(item, h5):
    """The :class:`Selection` of DataItem ``item``, its values read from the open file ``h5``."""
    dimensions = _ints(item.get("Dimensions"))
    if item.get("ItemType") == "HyperSlab":
        selection, data = item.findall("DataItem")
        assert (selection.get("Format"), data.get("Format")) == ("XML", "HDF")
        rank = len(dimensions)
        assert selection.get("Dimensions") == f"3 {rank}"
        start, stride, count = np.reshape(_ints(selection.text), (3, rank))
        reference, dataspace = data.text.strip(), _ints(data.get("Dimensions"))
        assert data.get("NumberType") == item.get("NumberType")
        assert data.get("Precision") == item.get("Precision")
    else:
        assert item.get("Format") == "HDF" and item.get("ItemType") is None
        reference, _, text = item.text.strip().partition("|")
        start, stride, count, dataspace = (_ints(part) for part in text.split(":"))
    file_name, dataset = reference.split(":")
    assert tuple(count) == dimensions, (count, dimensions)
    assert tuple(stride) == (1,) * len(dimensions) and tuple(start[1:]) == (0,) * (len(start) - 1)
    assert tuple(dataspace[1:]) == dimensions[1:]
    assert 0 <= start[0] and start[0] + count[0] <= dataspace[0], (start, count, dataspace)
    ds = h5[dataset]
    kind = {"Float": "f", "Int": "i"}[item.get("NumberType")]
    assert (ds.dtype.kind, ds.dtype.itemsize) == (kind, int(item.get("Precision"))), ds.dtype
    assert ds.shape[1:] == tuple(dataspace[1:]) and ds.shape[0] >= dataspace[0], (ds, dataspace)
    values = ds[start[0]:start[0] + count[0]]
    return Selection(file_name, dataset, int(start[0]), int(count[0]), tuple(dataspace),
                     dimensions, values)
