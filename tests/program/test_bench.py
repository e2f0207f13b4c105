"""`tts-petsc bench`: tiny versions of the benchmarks print their tables (no timing asserts)."""
import re

import pytest

from petsc4py import PETSc

from tts_petsc import bench


def test_case2_prints_cost_breakdown_and_accuracy(capsys):
    before = PETSc.Options().getAll()
    bench.case2(scale=0.005)                          # 49 s of Case 2, reference dt = 0.25 s
    out = capsys.readouterr().out
    assert PETSc.Options().getAll() == before         # per-run options do not leak
    for label in ("machine:", "software:", "wall time", "steps", "Newton iterations", "time per step",
                  "outside TSStep"):
        assert label in out
    for event in ("TSStep", "SNESSolve", "SNESFunctionEval", "SNESJacobianEval", "KSPSolve",
                  "MatLUFactorNum"):
        assert re.search(rf"^\s+{event}\s+\d+\s+[\d.]+", out, re.M), event
    assert re.search(r"main-climber\s+[\d.e+-]+ deg\s+[\d.e+-]+ deg", out)
    assert re.search(r"climber-sub\s+[\d.e+-]+ deg\s+[\d.e+-]+ deg", out)


@pytest.mark.slow
def test_tradeoff_prints_one_table_per_study(capsys, monkeypatch):
    monkeypatch.setenv(bench.SCALE_ENV, "0.01")        # 30 s simulated
    bench.tradeoff(dts=(1.0, 5.0), dt_ref=0.5, elements=(2,), elements_ref=4, dt_elements=1.0,
                   dt_element_error=(2.0,))
    out = capsys.readouterr().out
    header = bench.table_header()
    assert header.split()[:4] == ["study", "integrator", "dt", "s"]
    assert out.count(header) == 5                     # reference, (a), (b), (c), (c) dt error
    rows = [line.split() for line in out.splitlines() if re.match(r"(a:dt|b:integr|c:elems|c:dt) ", line)]
    studies = [r[0] for r in rows]
    assert studies.count("a:dt") == 2 and studies.count("b:integr") == 2 * len(bench.INTEGRATORS)
    assert studies.count("c:elems") == 1 and studies.count("c:dt") == 1
    assert {r[1] for r in rows if r[0] == "b:integr"} == set(bench.INTEGRATORS)
    for r in rows:
        assert len(r) == len(bench.COLUMNS), r        # study integrator dt elements wall steps err E
        float(r[6]), float(r[7])


@pytest.mark.slow
@pytest.mark.mpi
def test_sweep_prints_wall_times_and_speedup_of_1_and_2_ranks(capsys):
    """A tiny `bench sweep` (8 members of 10 .. 98 s): both mpiexec runs complete and their
    summaries agree (every member runs on one rank either way)."""
    walls = bench.sweep(scale=0.01)
    out = capsys.readouterr().out
    assert set(walls) == {1, 2}, out
    rows = [line.split() for line in out.splitlines() if re.match(r"\s+[12]\s+[\d.]+\s+8\s", line)]
    assert [r[0] for r in rows] == ["1", "2"] and rows[0][-1] == "1.00"
    assert "max relative difference 0.0e+00" in out and "bench sweep: speed-up on 2 ranks" in out


def test_case2_splits_the_time_outside_tsstep(capsys):
    bench.case2(scale=0.002)
    out = capsys.readouterr().out
    for label in ("state copies, norm", "outputs", "step hooks, loop"):
        assert re.search(rf"^\s+{label}\s+(\d+\s+)?[\d.]+\s+[\d.-]+", out, re.M), label


@pytest.mark.slow
@pytest.mark.parametrize("ranks", [(1,), pytest.param((1, 2), marks=pytest.mark.mpi)])
def test_scaling_prints_one_row_per_point(capsys, ranks):
    points = bench.scaling(scale=0.01, elements=(20, 60), ranks=ranks)     # 20 and 10 steps
    out = capsys.readouterr().out
    assert "MiB max" in out and "us/step/el" in out
    rows = [line.split() for line in out.splitlines() if re.match(r"\s+\d+\s+\d+\s+\d+\s", line)]
    assert [(int(r[0]), int(r[1])) for r in rows] == [(k, n) for k in ranks for n in (20, 60)]
    for point, row in zip(points, rows):
        assert "error" not in point, point
        assert point["status"] == "completed" and point["steps"] == bench.scaling_steps(point["elements"], 0.01)
        assert point["dofs"] == 9 * (point["elements"] + 1)
        assert 0 < point["per_step_s"] < 10 and 0 < point["setup_s"]
        assert point["rss_max_bytes"] > 50 * 2 ** 20                 # a Python with PETSc and numba
        assert point["rss_sum_bytes"] >= point["ranks"] * 50 * 2 ** 20
        assert len(row) == 15
        float(row[5]), float(row[6])


def test_hanging_prints_cost_per_step_and_its_parts(capsys):
    """A tiny `bench hanging` (0.3 s: 15 steps, 4 outputs with t = 0): one line a run, and the
    parts of the split add up to the total."""
    runs = bench.hanging(scale=0.3 / bench.hanging_bench.HANGING_END, repeats=2)
    out = capsys.readouterr().out
    assert [(r["steps"], r["outputs"]) for r in runs] == [(15, 4), (15, 4)]
    assert len(re.findall(r"^run \d: 15 steps, 4 outputs, [\d.]+ s wall: [\d.]+ ms a step", out, re.M)) == 2
    parts = [float(m) for m in re.findall(r"^  (?:residual|linear|rest|stepper|outputs|files)[^\n]*?\s([\d.]+)\s+[\d.]+$",
                                          out, re.M)]
    total = float(re.search(r"^  total \(outputs included\)\s+([\d.]+)", out, re.M).group(1))
    assert len(parts) == 8 and abs(sum(parts) - total) <= 1e-3 + 1e-3 * total
    assert all(r["residuals"] >= r["jacobians"] + 1 >= 2 for r in runs)      # Newton: F after each J
