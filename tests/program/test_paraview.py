"""The tether XDMF output, as files and as ParaView sees them.

The ParaView tests write a series whose node count changes at every output time (3, 5, 4, 6
nodes), read it with each of ParaView's XDMF readers under pvbatch (``tests/pv_probe.py``), and
compare every time, point, cell and array with what was written. The Xdmf3 readers read
``tether.xdmf`` and the legacy XDMFReader ``tether_xdmf2.xdmf`` (``tts_petsc.io.xdmf``: they need
different DataItem forms to select rows of the ragged datasets). The same comparison must flag a
file whose later steps point at an earlier step's mesh, which is what a writer with one fixed
topology produces; all three readers accept such a file without a word (they reshape the arrays
to whatever geometry they are given), so only a value-by-value check catches it.

Cell type: every XDMF reader in ParaView 5.11 turns ``Polyline`` topology into VTK_POLY_LINE
cells whatever ``NodesPerElement`` says (``vtkXdmfHeavyData::GetVTKCellType``,
``vtkXdmf3DataSet::GetVTKCellType``); no XDMF topology gives VTK_LINE. A two-point poly-line is
drawn and filtered as one segment, so each tether element is one such cell.
"""

import copy
import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

from tts_petsc.io.xdmf import TetherXdmfWriter, export_snapshot
from commands import CASE2, HELPERS, program, run
from xdmf_index import INDEX_NAMES, elements, grids, resolve

PROBE = HELPERS / "pv_probe.py"
READERS = ["XDMFReader", "Xdmf3ReaderS", "Xdmf3ReaderT"]
INDEX = {"XDMFReader": "tether_xdmf2.xdmf", "Xdmf3ReaderS": "tether.xdmf",
         "Xdmf3ReaderT": "tether.xdmf"}
NODE_COUNTS = (3, 5, 4, 6)
TIMES = (0.0, 0.1, 12.345678901234567, 600.0 + 1.0 / 3.0)
VTK_POLY_LINE = 4
RTOL = 1e-12
PVBATCH_TIMEOUT_S = 120

def paraview_test(function):
    """Marks a test that runs pvbatch (skipped without pvbatch or xvfb-run: tests/conftest.py)."""
    return pytest.mark.paraview(function)


def synthetic_series():
    """Output times of a remeshed tether: distinct values everywhere, node count 3, 5, 4, 6."""
    rng = np.random.default_rng(20240517)
    steps = []
    for time, n in zip(TIMES, NODE_COUNTS):
        material_coordinate = np.sort(rng.uniform(0.0, 20e3, n))
        points = np.column_stack([
            rng.normal(0.0, 300.0, n),
            rng.normal(0.0, 300.0, n),
            10e3 - material_coordinate + rng.normal(0.0, 1.0, n),
        ])
        node_kind = np.full(n, 2, dtype=np.int32)
        node_kind[0], node_kind[-1], node_kind[n // 2] = 0, 1, 3
        steps.append({
            "time": time,
            "points": points,
            "point_data": {
                "material_coordinate": material_coordinate,
                "velocity": rng.normal(0.0, 5.0, (n, 3)),
                "node_kind": node_kind,
            },
            "cell_data": {
                "tension": rng.uniform(1.0, 500.0, n - 1),
                "strain": rng.uniform(1e-6, 1e-3, n - 1),
            },
        })
    return steps


def write_series(directory, steps):
    with TetherXdmfWriter(directory) as writer:
        for step in steps:
            writer.write(step["time"], step["points"], step["point_data"], step["cell_data"])
    return Path(directory)


def _close(got, expected):
    got, expected = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
    return got.shape == expected.shape and np.allclose(got, expected, rtol=RTOL, atol=0.0)


def differences(steps, probe):
    """Every way in which what a reader saw differs from what was written (empty: identical)."""
    found = []
    times = [s["time"] for s in steps]
    if not _close(probe["times"], times):
        found.append(f"times {probe['times']} != {times}")
    for k, (step, seen) in enumerate(zip(steps, probe["steps"])):
        where = f"step {k} (t={step['time']!r})"
        if len(seen["leaves"]) != 1:
            found.append(f"{where}: {len(seen['leaves'])} datasets, expected 1")
            continue
        leaf = seen["leaves"][0]
        n = len(step["points"])
        if len(leaf["points"]) != n:
            found.append(f"{where}: {len(leaf['points'])} points, expected {n}")
        elif not _close(leaf["points"], step["points"]):
            found.append(f"{where}: point coordinates differ")
        cells = [[VTK_POLY_LINE, i, i + 1] for i in range(n - 1)]
        if leaf["cells"] != cells:
            found.append(f"{where}: cells {leaf['cells']}, expected {cells}")
        for center, expected_arrays in (("point_data", step["point_data"]),
                                        ("cell_data", step["cell_data"])):
            seen_arrays = leaf[center]
            if sorted(seen_arrays) != sorted(expected_arrays):
                found.append(f"{where}: {center} names {sorted(seen_arrays)}, "
                             f"expected {sorted(expected_arrays)}")
            for name, expected in expected_arrays.items():
                if name not in seen_arrays:
                    continue
                array = seen_arrays[name]
                values = np.asarray(array["values"], dtype=float)
                expected_2d = expected.reshape(len(expected), -1)
                if values.shape != expected_2d.shape:
                    found.append(f"{where}: {center} {name!r} has shape {values.shape}, "
                                 f"expected {expected_2d.shape}")
                elif not _close(values, expected_2d):
                    found.append(f"{where}: {center} {name!r} values differ")
                is_float = array["type"] in ("float", "double")
                if is_float != (expected.dtype.kind == "f"):
                    found.append(f"{where}: {center} {name!r} read as {array['type']}, "
                                 f"written as {expected.dtype}")
    if len(probe["steps"]) != len(steps):
        found.append(f"{len(probe['steps'])} time steps read, {len(steps)} written")
    return found


def run_probe(xdmf_path, reader, out_dir, check=True):
    """(what `reader` saw, pvbatch's stderr); a failed pvbatch fails the test, or with
    ``check=False`` gives (None, stderr)."""
    out = Path(out_dir) / f"probe_{reader}.json"
    out.unlink(missing_ok=True)
    command = ["xvfb-run", "-a", "pvbatch", str(PROBE), str(xdmf_path), reader, str(out)]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    result = subprocess.run(command, capture_output=True, text=True, env=env,
                            timeout=PVBATCH_TIMEOUT_S)
    if result.returncode != 0 or not out.exists():
        if not check:
            return None, result.stderr
        pytest.fail(f"{' '.join(command)} exited with {result.returncode}:\n"
                    f"{result.stderr[-4000:]}")
    return json.loads(out.read_text()), result.stderr


def reuse_mesh(xdmf_path, source, targets):
    """Make the grids `targets` reference grid `source`'s topology and geometry (a stale mesh)."""
    tree = ET.parse(xdmf_path)
    grids = tree.getroot().find("Domain").find("Grid").findall("Grid")
    for target in targets:
        for tag in ("Topology", "Geometry"):
            src, dst = grids[source].find(tag), grids[target].find(tag)
            dst.attrib.update(src.attrib)
            dst.remove(dst.find("DataItem"))
            dst.append(copy.deepcopy(src.find("DataItem")))
    tree.write(xdmf_path, encoding="utf-8", xml_declaration=True)


@pytest.fixture(scope="module")
def series(tmp_path_factory):
    steps = synthetic_series()
    return steps, write_series(tmp_path_factory.mktemp("series"), steps)


@pytest.mark.slow
@paraview_test
@pytest.mark.parametrize("reader", READERS)
def test_reader_sees_every_step_as_written(series, reader, tmp_path):
    steps, directory = series
    probe, stderr = run_probe(directory / INDEX[reader], reader, tmp_path)
    assert differences(steps, probe) == []
    assert "ERR|" not in stderr, stderr


@pytest.mark.slow
@paraview_test
@pytest.mark.parametrize("reader", READERS)
def test_each_reader_needs_its_own_index(series, reader, tmp_path):
    """Why there are two indexes: the Xdmf3 readers skip HyperSlab DataItems and XDMFReader
    cannot open the ``|start:stride:count:dataspace`` form (module doc of tts_petsc.io.xdmf)."""
    steps, directory = series
    (other,) = set(INDEX.values()) - {INDEX[reader]}
    probe, _ = run_probe(directory / other, reader, tmp_path, check=False)
    assert probe is None or differences(steps, probe) != []


STALE_FILES = {
    # step 2 (4 nodes) points at step 1's mesh (5 nodes); its own arrays stay
    "step 2 reuses step 1's mesh": (1, [2], ["step 2"]),
    # what a writer with one fixed topology (meshio's TimeSeriesWriter) would leave
    "every step reuses the first mesh": (0, [1, 2, 3], ["step 1", "step 2", "step 3"]),
}


@pytest.mark.slow
@paraview_test
@pytest.mark.parametrize("reader", READERS)
@pytest.mark.parametrize("corruption", list(STALE_FILES))
def test_comparison_detects_stale_topology(series, reader, corruption, tmp_path):
    steps, directory = series
    source, targets, stale_steps = STALE_FILES[corruption]
    for name in INDEX_NAMES + ("tether.h5",):
        shutil.copy(directory / name, tmp_path / name)
    stale = tmp_path / INDEX[reader]
    reuse_mesh(stale, source, targets)

    probe, _ = run_probe(stale, reader, tmp_path)
    found = differences(steps, probe)
    for step in stale_steps:
        assert any(f.startswith(step + " ") for f in found), (step, found)
    assert not any(f.startswith("step 0 ") for f in found), found


def test_index_is_complete_after_every_write(tmp_path):
    steps = synthetic_series()
    writer = TetherXdmfWriter(tmp_path, attributes={"version": "test"})
    indexes = [writer.xdmf_path, writer.xdmf2_path]
    assert [path.name for path in indexes] == list(INDEX_NAMES)
    for path in indexes:
        assert grids(path) == []  # a valid (empty) collection before the first write
    for k, step in enumerate(steps):
        writer.write(step["time"], step["points"], step["point_data"], step["cell_data"])

        for path in indexes:
            index_grids = grids(path)
            assert len(index_grids) == k + 1
            for grid, written in zip(index_grids, steps):
                n = len(written["points"])
                assert float(grid.find("Time").get("Value")) == written["time"]
                topology = grid.find("Topology")
                assert (topology.get("TopologyType"), topology.get("NodesPerElement"),
                        topology.get("NumberOfElements")) == ("Polyline", "2", str(n - 1))
                assert grid.find("Geometry").get("GeometryType") == "XYZ"
                expected = {"Topology": np.column_stack([np.arange(n - 1), np.arange(1, n)]),
                            "Geometry": written["points"]}
                for attribute in grid.findall("Attribute"):
                    center = {"Node": "point_data", "Cell": "cell_data"}[attribute.get("Center")]
                    expected[attribute.get("Name")] = written[center][attribute.get("Name")]
                    kind = "Scalar" if expected[attribute.get("Name")].ndim == 1 else "Vector"
                    assert attribute.get("AttributeType") == kind
                assert len(expected) == 2 + len(written["point_data"]) + len(written["cell_data"])
                with h5py.File(writer.h5_path, "r") as h5:
                    assert h5.attrs["version"] == "test"
                    for key, element in elements(grid).items():
                        selection = resolve(element.find("DataItem"), h5)
                        assert selection.file_name == writer.h5_path.name
                        assert selection.dimensions == expected[key].shape
                        np.testing.assert_array_equal(selection.values, expected[key])
    writer.close()
    with pytest.raises(RuntimeError, match="closed"):
        writer.write(99.0, steps[0]["points"], {}, {})


def test_export_snapshot_is_read_back_by_meshio(tmp_path):
    meshio = pytest.importorskip("meshio")
    step = synthetic_series()[1]
    path = export_snapshot(tmp_path / "snapshot.xdmf", step["points"], step["point_data"],
                           step["cell_data"])
    mesh = meshio.read(path)
    n = len(step["points"])
    np.testing.assert_array_equal(mesh.points, step["points"])
    assert [block.type for block in mesh.cells] == ["line"]
    np.testing.assert_array_equal(mesh.cells[0].data,
                                  np.column_stack([np.arange(n - 1), np.arange(1, n)]))
    assert sorted(mesh.point_data) == sorted(step["point_data"])
    for name, values in step["point_data"].items():
        np.testing.assert_array_equal(mesh.point_data[name], values)
    assert sorted(mesh.cell_data) == sorted(step["cell_data"])
    for name, values in step["cell_data"].items():
        np.testing.assert_array_equal(mesh.cell_data[name][0], values)


@pytest.mark.parametrize("time, points, point_data, cell_data, message", [
    (1.0, np.zeros((3, 3)), {}, {}, "greater than the previous"),
    (np.nan, np.zeros((3, 3)), {}, {}, "finite"),
    (3.0, np.zeros((3, 2)), {}, {}, r"shape \(n, 3\)"),
    (3.0, np.zeros((1, 3)), {}, {}, "n >= 2"),
    (3.0, np.zeros((3, 3)), {"velocity": np.zeros((2, 3))}, {}, r"expected \(3,\) or \(3, 3\)"),
    (3.0, np.zeros((3, 3)), {}, {"tension": np.zeros(3)}, r"expected \(2,\) or \(2, 3\)"),
    (3.0, np.zeros((3, 3)), {"a/b": np.zeros(3)}, {}, "not allowed"),
    (3.0, np.zeros((3, 3)), {"extra": np.zeros(3)}, {}, "differ from the first output's"),
])
def test_write_rejects_bad_input(tmp_path, time, points, point_data, cell_data, message):
    writer = TetherXdmfWriter(tmp_path)
    writer.write(2.0, np.zeros((3, 3)), {}, {})
    with pytest.raises(ValueError, match=message):
        writer.write(time, points, point_data, cell_data)
    for path in (writer.xdmf_path, writer.xdmf2_path):
        assert len(list(ET.parse(path).getroot().iter("Time"))) == 1
    with h5py.File(writer.h5_path, "r") as h5:
        assert len(h5["time"]) == 1 and list(h5["node_offset"]) == [0, 3]
        assert h5["geometry"].shape == (3, 3)


def test_heavy_data_is_not_locked_between_writes(tmp_path):
    """Another process (ParaView) can open tether.h5 while the run is still writing."""
    step = synthetic_series()[0]
    with TetherXdmfWriter(tmp_path) as writer:
        writer.write(step["time"], step["points"], step["point_data"], step["cell_data"])
        script = "import h5py, sys; print(len(h5py.File(sys.argv[1], 'r')['time']))"
        result = subprocess.run([sys.executable, "-c", script, str(writer.h5_path)],
                                capture_output=True, text=True, timeout=60)
        assert (result.returncode, result.stdout.strip()) == (0, "1"), result.stderr


@pytest.mark.slow
@paraview_test
def test_paraview_reads_a_remeshed_simulation_exactly(tmp_path):
    """End to end: a real run whose mesh is merged (12 -> 11 nodes at 435 s) and divided; ParaView
    (Xdmf3ReaderS) finds at every output the tether points (orbital frame) and element tensions
    that result.h5 holds, with the node count changing where /remesh says."""
    import h5py
    import numpy as np
    out = tmp_path / "run"
    proc = run(program(CASE2, "-o", out, "--quiet", "time.end=600", "time.output=50", "tether.elements=10",
                       "remesh.standard_length=1000", "remesh.max_length=1650", "remesh.min_length=490"),
               timeout=300)
    assert proc.returncode == 0, proc.stderr
    probe, _ = run_probe(out / "tether.xdmf", "Xdmf3ReaderS", tmp_path)
    with h5py.File(out / "result.h5") as f:
        times = f["time"][:]
        noff, eoff = f["tether/node_offset"][:], f["tether/element_offset"][:]
        X = f["tether/position_orbital"][:]
        T = f["tether/element_tension"][:]
        assert len(f["remesh/kind"]) >= 1
    assert [s["time"] for s in probe["steps"]] == list(times)
    counts = []
    for k, step in enumerate(probe["steps"]):
        (leaf,) = step["leaves"]
        points = np.array(leaf["points"])
        np.testing.assert_array_equal(points, X[noff[k]:noff[k + 1]])
        np.testing.assert_array_equal(np.asarray(leaf["cell_data"]["tension"]["values"]).ravel(),
                                      T[eoff[k]:eoff[k + 1]])
        counts.append(len(points))
    assert counts[0] == 12 and counts[-1] == 11        # the merge at 435 s is visible in ParaView
