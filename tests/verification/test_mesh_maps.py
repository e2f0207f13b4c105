"""TetherMesh's index maps (built in bulk from the known point numbering and the migration SF)
against PETSc's own per-point answers: cones, section offsets, the ``kind`` label; on 1 and 2 ranks."""
import pytest

from commands import checked, script


@pytest.mark.slow
@pytest.mark.parametrize("ranks", [1, pytest.param(2, marks=pytest.mark.mpi)])
def test_mesh_maps_match_petsc_point_queries(ranks):
    """tests/helpers/mesh_maps_probe.py checks every rank's maps and prints "ok" and the ranks that got there."""
    lines = checked(script("mesh_maps_probe.py"), ranks).split("\n")
    assert [line for line in lines if line.strip()][-1] == f"ok {list(range(ranks))}"
