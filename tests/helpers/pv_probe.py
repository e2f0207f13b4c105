"""Dump what a ParaView XDMF reader sees, at every time step, as JSON (run with pvbatch).

Usage: xvfb-run -a pvbatch tests/pv_probe.py FILE.xdmf READER OUT.json

READER is a paraview.simple reader name (XDMFReader, Xdmf3ReaderS, Xdmf3ReaderT). For each time
in the reader's TimestepValues the pipeline is updated at that time and every leaf dataset of the
output is written out: its class, points, cells (type and point ids) and all point and cell arrays.
Runs under pvbatch's own Python, so it imports only paraview, vtk, json and sys.
"""

import json
import sys

import paraview.simple as pvs
from paraview import vtk


def _array(array):
    n_comp = array.GetNumberOfComponents()
    values = [[array.GetComponent(i, c) for c in range(n_comp)]
              for i in range(array.GetNumberOfTuples())]
    return {"type": array.GetDataTypeAsString(), "components": n_comp, "values": values}


def _arrays(field_data):
    out = {}
    for i in range(field_data.GetNumberOfArrays()):
        array = field_data.GetAbstractArray(i)
        if array is None or not array.IsA("vtkDataArray"):
            out[str(i)] = {"type": "non-numeric", "components": 0, "values": []}
            continue
        out[array.GetName()] = _array(array)
    return out


def _dataset(data):
    cells = []
    for i in range(data.GetNumberOfCells()):
        ids = vtk.vtkIdList()
        data.GetCellPoints(i, ids)
        cells.append([data.GetCellType(i)] + [ids.GetId(j) for j in range(ids.GetNumberOfIds())])
    return {
        "class": data.GetClassName(),
        "points": [list(data.GetPoint(i)) for i in range(data.GetNumberOfPoints())],
        "cells": cells,
        "point_data": _arrays(data.GetPointData()),
        "cell_data": _arrays(data.GetCellData()),
    }


def _leaves(data):
    if data is None:
        return []
    if data.IsA("vtkCompositeDataSet"):
        leaves = []
        iterator = data.NewIterator()
        iterator.InitTraversal()
        while not iterator.IsDoneWithTraversal():
            leaves.extend(_leaves(iterator.GetCurrentDataObject()))
            iterator.GoToNextItem()
        return leaves
    return [_dataset(data)]


def main(path, reader_name, out_path):
    # the legacy XDMFReader calls its file property FileNames, the Xdmf3 readers FileName
    file_property = "FileNames" if reader_name == "XDMFReader" else "FileName"
    reader = getattr(pvs, reader_name)(**{file_property: [path]})
    times = [float(t) for t in reader.TimestepValues]
    steps = []
    for t in times:
        reader.UpdatePipeline(t)
        output = reader.GetClientSideObject().GetOutputDataObject(0)
        steps.append({
            "time": t,
            "output_class": None if output is None else output.GetClassName(),
            "leaves": _leaves(output),
        })
    with open(out_path, "w") as f:
        json.dump({"reader": reader_name, "times": times, "steps": steps}, f)


if __name__ == "__main__":
    main(*sys.argv[1:4])
