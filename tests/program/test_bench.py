"""`tts-petsc bench`: tiny versions of the benchmarks print their tables (no timing asserts)."""
import re

import numpy as np

import pytest

from petsc4py import PETSc

from tts_petsc import bench
from tts_petsc.bench.tables import markdown_report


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
def test_scaling_prints_one_row_per_point(capsys, ranks, tmp_path):
    points = bench.scaling(scale=0.01, elements=(20, 60), ranks=ranks, plot=tmp_path / "scaling.png")  # 20 and 10 steps
    out = capsys.readouterr().out
    assert "MiB max" in out and "us/step/el" in out and "output ms" in out
    rows = [line.split() for line in out.splitlines() if re.match(r"\s+\d+\s+\d+\s+\d+\s", line)]
    assert [(int(r[0]), int(r[1])) for r in rows] == [(k, n) for k in ranks for n in (20, 60)]
    for point, row in zip(points, rows):
        assert "error" not in point, point
        assert point["status"] == "completed" and point["steps"] == bench.scaling_steps(point["elements"], 0.01)
        assert point["dofs"] == 9 * (point["elements"] + 1)
        assert 0 < point["per_step_s"] < 10 and 0 < point["setup_s"]
        assert point["outputs"] == 2 and point["output_s"] > 0          # t = 0 and the end, files written
        assert point["rss_max_bytes"] > 50 * 2 ** 20                 # a Python with PETSc and numba
        assert point["rss_sum_bytes"] >= point["ranks"] * 50 * 2 ** 20
        assert len(row) == 16
        float(row[5]), float(row[6])
    assert f"figure: {tmp_path / 'scaling.png'}" in out
    assert (tmp_path / "scaling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_scaling_skips_a_point_that_does_not_fit(capsys, tmp_path):
    """A point the memory estimate refuses is a row saying so, not a process that fails."""
    points = bench.scaling(scale=0.01, elements=(10 ** 9,), ranks=(1,), plot=tmp_path / "scaling.png")
    out = capsys.readouterr().out
    assert points == [{"ranks": 1, "elements": 10 ** 9, "skipped": points[0]["skipped"]}]
    assert re.search(r"^\s+1\s+1000000000\s+skipped: the run needs about [\d.]+ GiB", out, re.M), out
    assert "no figure: no point was measured" in out and not (tmp_path / "scaling.png").exists()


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


def test_fidelity_prints_one_markdown_row_per_level_and_knob(capsys, tmp_path):
    """A tiny `bench fidelity`: 20 s of Case 2 on its own mesh (the default row's error against the
    reference at dt / 4 is the reference's own, Richardson), a knob, and a level the program does
    not know (n/a, not a crash); --markdown writes the report with the same table."""
    from tts_petsc.bench import fidelity_bench as fb
    scene = fb.merged(fb._paper("case2_up", 20.0 / 9800.0, 5.0), {})
    case = fb.Case("tiny", "Case 2, 20 s", scene, {}, {"dt": (("dt = 2.5 s", {"time": {"dt": 2.5}}),
                                                                ("dt = 0.25 s", {"time": {"dt": 0.25}}))})
    levels = (fb.Level("elastic green", {}), fb.Level("made up", {"tether": {"no_such_key": 1}}))
    page = tmp_path / "fidelity.md"
    with markdown_report(page, "tts-petsc bench fidelity"):
        rows = fb.fidelity(scale=1.0, cases=[case], levels=levels)
    out = capsys.readouterr().out
    assert [(r[1], r[2]) for r in rows] == [("elastic green", "reference: 2 elements, dt = 0.25 s"),
                                           ("elastic green", "2 elements, dt = 1 s"),
                                           ("elastic green", "dt = 2.5 s"), ("elastic green", "dt = 0.25 s"),
                                           ("made up", "2 elements, dt = 1 s"),
                                           ("elastic green", "reference's own time-step error (Richardson)")]
    assert all(len(r) == len(fb.COLUMNS) for r in rows)
    steps, errors = fb.COLUMNS.index("steps"), slice(fb.COLUMNS.index("steps") + 1, len(fb.COLUMNS))
    assert rows[0][errors.start] == "(reference)" and rows[4][3] == "n/a (not available)"
    ref, default, coarse, again, _, richardson = rows
    assert [float(v) for v in again[errors]] == [0.0] * 4      # the reference's self-error: runs paired
    assert [int(r[steps]) for r in (ref, default, coarse, again)] == [80, 20, 8, 80]
    error, coarse_error = float(default[errors.start]), float(coarse[errors.start])
    assert 0 < error < coarse_error and all(float(v) > 0 for v in coarse[errors])
    assert float(richardson[errors.start]) == pytest.approx(error / 15, rel=0.01)
    assert float(default[3]) > 0 and float(default[4]) > 0        # wall and CPU seconds
    assert "| scene | level | numerics | wall s |" in out and fb.markdown_row(rows[4]) in out
    text = page.read_text()
    table = "\n".join([fb.markdown_row(fb.COLUMNS), fb.markdown_row(["---"] * len(fb.COLUMNS))]
                      + [fb.markdown_row(r) for r in rows])
    assert text.startswith("<!-- written by `tts-petsc bench fidelity`") and table in text


def _peers_configs():
    from tts_petsc.bench import peers_bench as pb
    return (pb.Config(pb.IMPLICIT, "N = 5, BDF2 dt 0.05", {"tether": {"elements": 5}, "time": {"dt": 0.05}}, pb.BDF2),
            pb.Config(pb.EXPLICIT, "N = 5, not a key", {"tether": {"no_such_key": 1}}, {}),
            pb.Config(pb.MOORDYN, "N = 5, RK4 dt 5 ms", {"segments": 5, "dt": 0.005}))


def _peers_rows(out: str) -> dict:
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in out.splitlines() if line.startswith("| ")]
    return {tuple(r[:2]): r for r in rows}


def test_peers_prints_every_run_and_the_fastest_per_error_level(capsys, monkeypatch, tmp_path):
    from tts_petsc.bench import peers_bench as pb
    monkeypatch.setattr(pb.peers_moordyn, "available", lambda: None)          # MoorDyn absent
    page = tmp_path / "peers.md"
    with markdown_report(page, "tts-petsc bench peers"):
        result = pb.peers(scale=0.1, configs=_peers_configs(), repeats=1)   # 6 s; error over 1-3 s
    out = capsys.readouterr().out
    assert result["reference"] == 0.0                     # the reference against itself
    assert "reference: lumped-mass RK4, N = 100 (computed at run time)" in out
    assert "the reference's error against itself: 0 m" in out
    assert "| code | configuration | run wall s | steps | per step us | end-mass error m | error 10-16 s m |" in out
    rows = _peers_rows(out)
    implicit = rows[(pb.IMPLICIT, "N = 5, BDF2 dt 0.05")]
    assert int(implicit[3]) == 120 and float(implicit[2]) > 0
    error, early = float(implicit[5]), float(implicit[6])
    assert 0 < early <= error < 50                          # a coarse run, near the reference
    assert rows[(pb.EXPLICIT, "N = 5, not a key")][2] == "n/a (not available)"
    assert not any(code == pb.MOORDYN for code, _ in rows) and "MoorDyn is not installed" in out
    summary = result["summary"]
    assert [r[0] for r in summary] == [f"{level:g} m" for level in pb.LEVELS] + [
        "per step at N = 20", "whole process, N = 20, 6 s", "whole process, N = 100, 6 s",
        "one-step run (whole process)"]
    assert re.fullmatch(r"best [\d.]+ s, median [\d.]+ s", summary[-1][1]), summary[-1]      # both completed
    assert re.fullmatch(r"best [\d.]+ s, median [\d.]+ s", summary[-1][2]), summary[-1]
    assert summary[-1][3] == "not installed (pip install moordyn)"
    assert "A step is one integration step: for tts-petsc explicit one kick-drift-kick sub-step" in out
    for level, row in zip(pb.LEVELS, summary):
        assert row[1] == ("N = 5, BDF2 dt 0.05: " + implicit[2][:-1] if error <= level else "not reached") \
            or row[1].startswith("N = 5, BDF2 dt 0.05: ") == (error <= level)
        assert row[2] == "n/a (not available)" and row[3] == "not installed (pip install moordyn)"
    header = "| end-mass error (max over 10-30 s) | tts-petsc implicit | tts-petsc explicit | MoorDyn |"
    assert header in out
    text = page.read_text()
    assert "\n\nmachine: " in text and header + "\n| --- |" in text


def test_peers_counts_the_explicit_sub_steps_as_its_steps():
    """An explicit row's steps are its kick-drift-kick sub-steps, not its output intervals."""
    from tts_petsc.bench import peers_bench as pb
    from tts_petsc.bench import peers_reference as pr
    ref = pb.reference(0.1)
    row = pb.run_tts(pb._explicit(5), ref, 0.1)                   # 6 s: 60 output intervals
    k, m = 2 * pr.AXIAL_STIFFNESS / (pr.LENGTH / 5), pr.LINEAR_DENSITY * pr.LENGTH / 5
    per_interval = int(np.ceil(pb.OUTPUT / (0.25 * 2 / np.sqrt(2 * k / m))))   # an inner node's limit
    assert not row.note and row.steps == 60 * per_interval > 60
    assert row.per_step == pytest.approx(row.wall / row.steps)


def test_peers_runs_moordyn_on_the_same_scene(capsys):
    pytest.importorskip("moordyn")
    from tts_petsc.bench import peers_bench as pb
    result = pb.peers(scale=0.1, configs=_peers_configs()[2:], repeats=1)
    out = capsys.readouterr().out
    row = _peers_rows(out)[(pb.MOORDYN, "N = 5, RK4 dt 5 ms")]
    assert int(row[3]) == 1200 and 0 < float(row[5]) < 50
    assert result["summary"][-4][3] == result["summary"][-3][3] == result["summary"][-2][3] == "-"   # no N = 20, 100
    assert re.fullmatch(r"best [\d.]+ s, median [\d.]+ s", result["summary"][-1][3])
    assert "MoorDyn is not installed" not in out and "| MoorDyn 2" in out


def test_peers_reference_is_second_order_in_the_segment_length():
    from tts_petsc.bench import peers_reference as pr
    times = pr.window_times(0.1)
    coarse, fine, finer = (pr.end_mass_track(n, times) for n in (20, 40, 80))
    ratio = np.abs(fine - coarse).max() / np.abs(finer - fine).max()
    assert 2.5 < ratio < 5.5          # 4: second order (3.2 over 1-3 s: the taut front of the fall)
    cached_times, track, notes = pr.load_cache()
    assert cached_times[0] == pytest.approx(10.0) and cached_times[-1] == pytest.approx(30.0)
    assert track.shape == (len(cached_times), 3) and notes[0].endswith("N = 800, RK4 at 0.25 h / c")
    assert notes[1].startswith("10-16 s: max |x_400 - x_200|") and notes[2].startswith("10-30 s:")


@pytest.mark.slow
@pytest.mark.mpi
def test_ranks_runs_1_and_2_ranks_alternating_and_prints_the_ratio(capsys, tmp_path):
    """A tiny `bench ranks` (200 elements, a few sub-steps): every run completes, the rows
    alternate 1 and 2 ranks with the chain's sub-step count, and the Markdown has both tables."""
    from tts_petsc.bench import ranks_bench as rb
    page = tmp_path / "ranks.md"
    with markdown_report(page, "tts-petsc bench ranks"):
        result = rb.ranks(scale=1.0, elements=200, rounds=2)
    out = capsys.readouterr().out
    assert [(r, k) for r, k, _ in result["runs"]] == [(1, 1), (1, 2), (2, 1), (2, 2)]
    assert all("error" not in got and got["steps"] == 1 for _, _, got in result["runs"]), result["runs"]
    # 200 elements of 5 m: the stable step 0.25 x 2 / sqrt(4 EA / (l0 rho A l0)) = 0.25 l0 / c
    n = result["substeps"]
    assert n == int(np.ceil(rb.END / (0.25 * 5.0 / np.sqrt(1.44e5 / 2.88e-3)) * (1 - 1e-9))) > 1
    rows = [line.split() for line in out.splitlines() if re.match(r"\s+[12]\s+[12]\s+\d+\s", line)]
    assert [(int(r[1]), int(r[2])) for r in rows] == [(1, n), (2, n)] * 2
    assert all(len(r) == len(rb.COLUMNS) for r in rows)
    assert set(result["best"]) == {1, 2} and re.search(r"bench ranks: 2 ranks [\d.]+x faster a sub-step than 1", out)
    text = page.read_text()
    assert "| round | ranks | sub-steps | run wall s | us a sub-step | 1-sub-step run wall s | us a sub-step net " \
           "| process wall s |" in text
    assert "| ranks | best of 2: us a sub-step | net of the 1-sub-step run |" in text


def test_ranks_without_mpiexec_says_so_in_one_line(capsys, monkeypatch):
    from tts_petsc.bench import ranks_bench as rb
    monkeypatch.setattr(rb.shutil, "which", lambda name: None)
    assert rb.ranks(elements=200) == {"error": "mpiexec not found"}
    assert capsys.readouterr().out == ("bench ranks: mpiexec is not on the PATH (apt-get install openmpi-bin): "
                                       "nothing measured\n")
