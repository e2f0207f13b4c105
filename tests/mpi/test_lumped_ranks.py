"""``tether.mass = "lumped"`` runs on one rank for now: on two it is refused with one line, exit 2."""
import pytest

from commands import REPO, one_error_line, run_program


@pytest.mark.mpi
def test_lumped_on_two_ranks_is_refused(tmp_path):
    done = run_program(REPO / "runs" / "swing_lumped.toml", "-o", tmp_path / "out", "time.end=1", ranks=2)
    line = one_error_line(done, ranks=2)
    assert "tether.mass = \"lumped\" on 2 MPI ranks" in line and "tether.mass = \"consistent\"" in line
