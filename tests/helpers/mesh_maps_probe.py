"""TetherMesh's index maps against PETSc's own per-point answers, on every rank
(tests/verification/test_mesh_maps.py): each local element and vertex against DMPlex and
PetscSection queries, for tethers of 2, 7 and 50 elements; prints "ok" and the ranks that got
through (from rank 0).

Usage: [mpiexec -n 2] python tests/helpers/mesh_maps_probe.py
"""
import numpy as np
import petsc4py

petsc4py.init([])
from petsc4py import PETSc  # noqa: E402

from scenes import make_scene  # noqa: E402
from tts_petsc.initial import build_nodes  # noqa: E402
from tts_petsc.mesh import DOFS_PER_NODE, TetherMesh  # noqa: E402,F401

climber = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 1.0, "distance": 9800.0}
remesh = {"standard_length": 1000.0, "max_length": 1650.0, "min_length": 490.0, "tolerance": 1e-3}
comm = PETSc.COMM_WORLD
for n, climbers in ((2, [climber]), (7, []), (50, [dict(climber, distance=5000.0), dict(climber, start=4321.0, distance=4000.0)])):
    nodes = build_nodes(make_scene(tether={"elements": n}, climbers=climbers, remesh=remesh))
    mesh = TetherMesh(nodes, comm)
    dm, sec, gsec = mesh.dm, mesh.section, mesh.global_section
    v_start, v_end = dm.getDepthStratum(0)
    c_start, c_end = dm.getHeightStratum(0)
    # Vertices: node ids agree with the material coordinates (DMPlex coordinates), kinds with the label.
    coords = dm.getCoordinatesLocal().getArray()
    assert np.array_equal(coords, nodes.material[mesh.vertex_node]), n
    kinds = [dm.getLabelValue("kind", v) for v in range(v_start, v_end)]
    assert np.array_equal(kinds, nodes.kind[mesh.vertex_node]), n
    for i, v in enumerate(range(v_start, v_end)):
        goff = gsec.getOffset(v)
        assert mesh.owned[i] == (goff >= 0)
        assert mesh.vertex_global_dofs[i, 0] == (goff if goff >= 0 else -goff - 1)
        assert mesh.vertex_local_dofs[i, 0] == sec.getOffset(v)
    # Elements: the cone's vertices, oriented along the tether, join consecutive nodes.
    for k, c in enumerate(range(c_start, c_end)):
        assert sorted(dm.getCone(c) - v_start) == sorted(mesh.cell_vertices[k]), (n, k)
    assert np.array_equal(mesh.cell_nodes[:, 1] - mesh.cell_nodes[:, 0], np.ones(c_end - c_start)), n
    # Every element and every node exactly once over the ranks.
    cells = comm.tompi4py().allgather(mesh.cell_nodes[:, 0].tolist())
    owned = comm.tompi4py().allgather(mesh.owned_nodes.tolist())
    assert sorted(sum(cells, [])) == list(range(nodes.count - 1)), n
    assert sorted(sum(owned, [])) == list(range(nodes.count)), n
    if comm.size > 1:
        assert all(len(c) > 0 for c in cells), n
done = comm.tompi4py().gather(comm.rank)     # every rank got here
if comm.rank == 0:
    print("ok", sorted(done))
