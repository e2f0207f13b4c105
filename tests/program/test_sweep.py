"""`tts-petsc sweep` (README "Sweeps"), run as a user runs it: sweep files expanded into members;
a sweep on 2 ranks whose summary equals what every member's own result.h5 gives; failures
isolated (a bad override, a solver failure, a member time limit); a second run that runs
nothing; an interrupted sweep resumed; groups of 2 ranks; refusals that end every rank; a plot
from a summary alone."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from tts_petsc.io.results import open_result
from tts_petsc.physics.profiles import climber_path
from tts_petsc.scene import parse_override, scene_from_dict
from tts_petsc.sweep import SweepError, load_sweep
from tts_petsc.sweep.spec import toml_value
from commands import CASE2, FREE_FALL, LIBRATION, REPO, mpiexec, program, program_env, script
from commands import error_lines as our_errors

DISCRETIZATION_10 = REPO / "runs" / "paper" / "discretization_10.toml"
TIMEOUT = 240


def sweep_command(*args, ranks=None):
    return mpiexec(program(*args, command="sweep"), ranks or 1)


def run(command, timeout=TIMEOUT):
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=program_env(), cwd=REPO)


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def q(path) -> str:
    return toml_value(str(path))


def summary_rows(directory):
    with open(directory / "summary.csv", newline="") as stream:
        return {row["name"]: row for row in csv.DictReader(stream)}


# ---------------------------------------------------------------------------------------------
# Sweep files
# ---------------------------------------------------------------------------------------------


def test_members_are_the_product_of_variants_grid_and_zips_in_order(tmp_path):
    sweep = load_sweep(write(tmp_path / "s.toml", f"""
scene = {q(CASE2)}
name = "ex"
[set]
time.end = 10.0
[grid]
climbers.0.speed = [1.0, 2.0]
"climbers.0.tau" = [0.1, 0.3, 0.5]      # a quoted key: the same as a dotted one
[[zip]]
time.output = [1.0, 2.0]
time.dt = [0.5, 1.0]
[[variants]]
label = {{ kind = "a" }}
[[variants]]
scene = {q(LIBRATION)}
initial.pitch_deg = 3.0
"""))
    assert len(sweep.members) == 2 * 6 * 2
    first, last = sweep.members[0], sweep.members[-1]
    assert first.name == "000_kind=a_speed=1_tau=0.1_output=1_dt=0.5"
    assert first.overrides == ("time.end=10.0", "climbers.0.speed=1.0", "climbers.0.tau=0.1",
                               "time.output=1.0", "time.dt=0.5", 'name="ex/000_kind=a_speed=1_tau=0.1_output=1_dt=0.5"')
    # zip fastest, then the grid's last key, its first key, and the variants slowest
    assert [m.parameters.get("time.dt") for m in sweep.members[:2]] == [0.5, 1.0]
    assert [m.parameters["climbers.0.tau"] for m in sweep.members[:6:2]] == [0.1, 0.3, 0.5]
    assert sweep.members[6].parameters["climbers.0.speed"] == 2.0
    assert last.name.startswith("023_scene=libration_4el_pitch_deg=3_speed=2_tau=0.5_output=2_dt=1")
    assert last.parameters == {"scene": str(LIBRATION), "initial.pitch_deg": 3.0, "climbers.0.speed": 2.0,
                               "climbers.0.tau": 0.5, "time.output": 2.0, "time.dt": 1.0}
    assert first.parameters["label.kind"] == "a" and last.scene_path == LIBRATION
    assert len({m.name for m in sweep.members}) == len(sweep.members)
    scene, overrides = first.load_scene()
    assert (scene.climbers[0].speed, scene.climbers[0].tau, scene.time.output, scene.time.dt, scene.name) == \
        (1.0, 0.1, 1.0, 0.5, "ex/" + first.name)
    with pytest.raises(Exception, match="the scene has no climbers"):      # a member failure, not a refusal
        last.load_scene()
    # The same file gives the same fingerprint; another base scene content another one.
    assert load_sweep(tmp_path / "s.toml").fingerprint == sweep.fingerprint
    copy = write(tmp_path / "case2.toml", CASE2.read_text().replace("mass = 100.0", "mass = 101.0"))
    other = write(tmp_path / "t.toml", (tmp_path / "s.toml").read_text().replace(q(CASE2), q(copy)))
    assert load_sweep(other).fingerprint != sweep.fingerprint


def test_time_after_arrival_sets_each_members_end(tmp_path):
    sweep = load_sweep(write(tmp_path / "s.toml", f"""
scene = {q(CASE2)}
time_after_arrival = 100.0
[grid]
climbers.0.speed = [1.0, 4.0]
climbers.0.profile = ["constant", "start-stop"]
"""))
    ends = [m.load_scene()[0].time.end for m in sweep.members]
    assert ends == pytest.approx([9900.0, 9800 * 1.2 + 100, 2550.0, 2450 * 1.2 + 100], rel=1e-15)
    assert sweep.members[1].load_scene()[1][-1].startswith("time.end=")


@pytest.mark.parametrize("value", ["plain", 'quote " and \\ back', "tab\tnew\nline", "Zoë 🚀", "del\x7f",
                                   1, -0.0, 1e-5, 1e300, math.inf, True,
                                   [1, 2.5, "x"], [{"mass": 1.0, "start": 5.0, "direction": "up"}]])
def test_values_go_back_to_the_scene_as_toml(value):
    path, parsed = parse_override("climbers=" + toml_value(value))
    assert parsed == value and type(parsed) is type(value)


BAD = {
    "unknown-key": ("grd = {}", "did you mean 'grid'"),
    "no-scene": ("!name = 'x'", "scene: missing"),
    "scene-missing": ("!scene = 'nope.toml'", "no such scene file"),
    "grid-not-array": ("[grid]\ntime.end = 5.0", "grid.time.end = 5.0: must be an array of the values"),
    "grid-empty": ("[grid]\ntime.end = []", "is empty"),
    "zip-lengths": ("[[zip]]\ntime.end = [1.0, 2.0]\ntime.dt = [1.0]", "need the same number of values"),
    "twice": ("[set]\ntime.end = 5.0\n[grid]\ntime.end = [1.0]", "time.end is set in both [set] and [grid]"),
    "group-size": ("group_size = 0", "group_size = 0: must be an integer >= 1"),
    "time-limit": ("member_time_limit = -1", "member_time_limit = -1: must be a number > 0"),
    "date": ("[set]\ntime.end = 2024-01-01", "dates and times are not scene values"),
    "not-toml": ("[grid\n", "not valid TOML"),
    "arrival-and-end": ("time_after_arrival = 10\n[set]\ntime.end = 5.0", "use one of them"),
    "label": ("[[variants]]\nlabel = { x = [1] }", "must be a table of numbers or strings"),
    "variants": ("variants = [1, 2]", "must be tables"),
    "too-many": ("[grid]\n" + "".join(f"time.k{i} = {list(range(10))}\n" for i in range(6)), "at most 100,000"),
}


def bad_sweep(tmp_path, case):
    text, _ = BAD[case]
    body = text[1:] if text.startswith("!") else f"scene = {q(CASE2)}\n{text}"      # "!": no base scene line
    return write(tmp_path / f"{case}.toml", body)


@pytest.mark.parametrize("case", list(BAD))
def test_bad_sweep_files_are_refused_with_the_key_the_value_and_the_fix(tmp_path, case):
    with pytest.raises(SweepError) as error:
        load_sweep(bad_sweep(tmp_path, case))
    message = str(error.value)
    assert BAD[case][1] in message and "\n" not in message and str(tmp_path) in message


def refused(done, fragment, ranks):
    assert done.returncode == 2, done.stderr[-2000:]
    errors = our_errors(done.stderr, ranks)
    assert len(errors) == 1 and fragment in errors[0], done.stderr[-2000:]


@pytest.mark.slow
def test_bad_sweep_files_end_the_program_with_exit_2_and_write_nothing(tmp_path):
    for case in ("grid-not-array", "zip-lengths", "scene-missing"):
        done = run(sweep_command(bad_sweep(tmp_path, case), "-o", tmp_path / "out"))
        refused(done, BAD[case][1], 1)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("ranks", [1, pytest.param(2, marks=pytest.mark.mpi)])
def test_refusals_end_every_rank_with_one_line(tmp_path, ranks):
    out = tmp_path / "out"
    refused(run(sweep_command(bad_sweep(tmp_path, "twice"), "-o", out, ranks=ranks)), "is set in both", ranks)
    good = write(tmp_path / "good.toml", f"scene = {q(CASE2)}\n[grid]\ntime.end = [2.0, 3.0]\n")
    refused(run(sweep_command(good, "-o", out, "--group-size", "3", ranks=ranks)),
            f"the job has {ranks} MPI rank(s)", ranks)
    refused(run(sweep_command(good, ranks=ranks)), "sweep needs -o/--output DIR", ranks)
    assert not out.exists()
    listed = run(sweep_command(good, "--list", ranks=ranks))
    assert listed.returncode == 0 and listed.stdout.count("000_end=2") == 1, listed.stderr
    # A directory that holds another sweep's summary.
    done = run(sweep_command(good, "-o", out, "--quiet", ranks=ranks))
    assert done.returncode == 0, done.stderr
    other = write(tmp_path / "other.toml", f"scene = {q(CASE2)}\n[grid]\ntime.end = [4.0]\n")
    stamp = (out / "summary.csv").stat().st_mtime_ns
    refused(run(sweep_command(other, "-o", out, ranks=ranks)), "holds the summary of sweep 'good'", ranks)
    assert (out / "summary.csv").stat().st_mtime_ns == stamp
    forced = run(sweep_command(other, "-o", out, "--quiet", "--force", ranks=ranks))
    assert forced.returncode == 0, forced.stderr
    assert list(summary_rows(out)) == ["000_end=4"]


# ---------------------------------------------------------------------------------------------
# A sweep on 2 ranks: every member's folder, and a summary that is what each result.h5 gives
# ---------------------------------------------------------------------------------------------


MAIN = f"""
scene = {q(CASE2)}
name = "main"
samples = [50.0, 100.0]
[set]
time.output = 10.0

[[variants]]                      # 0: arrives at 150 s
time.end = 300.0
time.dt = 0.25
climbers.0.distance = 150.0
[[variants]]                      # 1: its own PETSc option
time.end = 200.0
climbers.0.speed = 2.0
climbers.0.distance = 150.0
petsc.ts_bdf_order = 1
[[variants]]                      # 2: start-stop, arrives at 225 s
time.end = 400.0
climbers.0.profile = "start-stop"
climbers.0.tau = 0.5
climbers.0.distance = 150.0
[[variants]]                      # 3: ends before the arrival: no residual
time.end = 60.0
climbers.0.speed = 4.0
[[variants]]                      # 4: a solver failure
time.end = 60.0
petsc.snes_max_it = 1
[[variants]]                      # 5: a bad override
climbers.1.speed = 2.0
[[variants]]                      # 6: remeshing (a merge at 435 s)
scene = {q(DISCRETIZATION_10)}
time.end = 500.0
[[variants]]                      # 7: slack all the time
scene = {q(FREE_FALL)}
"""


def figures_from_result(path):
    """The summary's figures recomputed from a member's result.h5 alone (tts_petsc/sweep/figures.py)."""
    with open_result(path) as f:
        t = f["time"][()]
        alpha, beta = np.degrees(f["libration/alpha"][()]), np.degrees(f["libration/beta"][()])
        offsets = f["tether/element_offset"][()]
        tension = f["tether/element_tension"][()]
        force = f["climbers/drive_force"][()]
        satellites = f["satellites/position_orbital"][()]
        energy, work = f["energy/total"][()], f["energy/drive_work"][()]
        position = f["climbers/position_orbital"][()]
        scene = scene_from_dict(json.loads(f.attrs["scene"]))
        attrs = dict(f.attrs)
    arrivals = [c.delay + c.distance / c.speed * (1 + c.tau if c.profile == "start-stop" else 1)
                for c in scene.climbers]
    arrival = max(arrivals, default=0.0)
    after = t >= arrival - 1e-6
    chord = satellites[:, 1] - satellites[:, 0]
    chord_alpha = np.arctan2(chord[:, 0], chord[:, 2])
    chord_beta = np.arctan(-chord[:, 1] / (chord[:, 2] * np.cos(chord_alpha) + chord[:, 0] * np.sin(chord_alpha)))
    slack = sum(t[k] - t[k - 1] for k in range(1, len(t)) if tension[offsets[k]:offsets[k + 1]].min() <= 0)
    rate = np.array([[climber_path(c, s)[1] for c in scene.climbers] for s in t]).reshape(force.shape)
    fixed = scene.main.fixed or scene.sub.fixed
    moved = satellites[-1] - satellites[0]
    none = [math.nan] * alpha.shape[1]
    figures = {
        "max_abs_alpha_deg": np.abs(alpha).max(0), "max_abs_beta_deg": np.abs(beta).max(0),
        "residual_alpha_deg": np.abs(alpha[after]).max(0) if after.any() else none,
        "residual_beta_deg": np.abs(beta[after]).max(0) if after.any() else none,
        "residual_tether_alpha_deg": np.degrees(np.abs(chord_alpha[after]).max()) if after.any() else math.nan,
        "residual_tether_beta_deg": np.degrees(np.abs(chord_beta[after]).max()) if after.any() else math.nan,
        "tension_min_N": tension[:offsets[len(t)]].min(), "tension_max_N": tension[:offsets[len(t)]].max(),
        "slack_time_s": slack,
        "max_drive_force_N": np.abs(force).max(0), "max_drive_power_W": np.abs(force * rate).max(0),
        "drive_work_J": work[-1],
        "energy_residual_J": math.nan if fixed else np.abs(energy - energy[0] - work).max(),
        "main_displacement_m": np.linalg.norm(moved[0]), "sub_displacement_m": np.linalg.norm(moved[1]),
        "main_displacement_z_m": moved[0, 2], "sub_displacement_z_m": moved[1, 2],
        "last_arrival_s": arrival,
    }
    samples = {}
    for s in (50.0, 100.0):
        k = np.flatnonzero(np.abs(t - s) <= 1e-6)
        samples[s] = (position[k[0]], alpha[k[0]]) if len(k) else None
    return figures, samples, attrs


def expected_columns(figures):
    """The summary's columns of one member's figures: a list figure as its max and its entries."""
    out = {}
    for name, value in figures.items():
        if np.ndim(value) == 0:
            out[name] = float(value)
            continue
        values = [float(v) for v in value]
        finite = [v for v in values if not math.isnan(v)]
        if values:
            out[name] = max(finite) if finite else math.nan
        kind = "climber" if "drive" in name else "line"
        out.update({f"{name}.{kind}{k}": v for k, v in enumerate(values)})
    return out


def same(a, b, rel=1e-12):
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=rel, abs=1e-300)


@pytest.mark.slow
@pytest.mark.mpi
def test_sweep_on_two_ranks_matches_every_members_result_and_isolates_failures(tmp_path):
    sweep_file = write(tmp_path / "main.toml", MAIN)
    out = tmp_path / "out"
    done = run(sweep_command(sweep_file, "-o", out, ranks=2))
    assert done.returncode == 3, done.stderr[-3000:]                   # two members failed
    errors = our_errors(done.stderr, 2)
    assert len(errors) == 1 and "2 of 8 members failed" in errors[0], done.stderr[-3000:]
    progress = [line for line in done.stdout.splitlines() if line.startswith("tts-petsc: [")]
    assert len(progress) == 8 and progress[-1].startswith("tts-petsc: [8/8]")   # one line each, rank 0 only
    rows = summary_rows(out)
    names = load_sweep(sweep_file).members
    assert list(rows) == [m.name for m in names]
    status = {name: row["status"] for name, row in rows.items()}
    assert [status[m.name] for m in names] == ["completed"] * 4 + ["failed"] * 2 + ["completed"] * 2
    assert "DIVERGED_MAX_IT" in rows[names[4].name]["reason"]
    assert rows[names[5].name]["reason"].startswith("bad input: 'climbers.1.speed=2.0': the scene has 1 climber(s)")
    assert {row["group"] for row in rows.values()} == {"0", "1"}                 # both groups ran members
    assert not (out / "members" / names[5].name / "result.h5").exists()
    with h5py.File(out / "summary.h5", "r") as h5:
        assert [n.decode() for n in h5["name"][()]] == list(rows)
        columns = json.loads(h5.attrs["columns"])
        assert columns == list(next(iter(rows.values())))
        h5_figures = {name: h5["figures"][name][()] for name in h5["figures"]}
        h5_run = {name: h5["run"][name][()] for name in h5["run"]}
        sample_time = h5["samples/time"][()]
        sample_position = h5["samples/climbers_position_orbital_m"][()]
        sample_alpha = h5["samples/alpha_deg"][()]
    np.testing.assert_array_equal(sample_time, [50.0, 100.0])
    checked = 0
    for i, member in enumerate(names):
        folder = out / "members" / member.name
        row = rows[member.name]
        if i == 5:
            continue
        assert (folder / "result.h5").is_file() and (folder / "tether.xdmf").is_file()
        figures, samples, attrs = figures_from_result(folder / "result.h5")
        assert attrs["status"] == row["status"] and int(attrs["steps"]) == int(row["steps"])
        assert int(attrs["remesh_events"]) == int(row["remesh_events"]) == int(h5_run["remesh_events"][i])
        if row["status"] != "completed":
            continue
        for column, value in expected_columns(figures).items():
            assert same(float(row[column] or "nan"), value), (member.name, column, row[column], value)
            assert same(float(h5_figures[column][i]), value), (member.name, column)
            checked += 1
        for k, s in enumerate((50.0, 100.0)):
            if samples[s] is None:
                assert np.isnan(sample_alpha[i, k]).all()
                continue
            position, alpha = samples[s]
            np.testing.assert_allclose(sample_position[i, k, :len(position)], position, rtol=1e-13)
            np.testing.assert_allclose(sample_alpha[i, k, :len(alpha)], alpha, rtol=1e-13)
        options = json.loads(attrs["petsc_options"])
        assert options.get("ts_bdf_order") == ("1" if i == 1 else "2" if i < 7 else None)      # no leaking
        assert attrs["mpi_size"] == 1
    assert checked > 100
    remeshed, fallen, short = rows[names[6].name], rows[names[7].name], rows[names[3].name]
    assert int(remeshed["remesh_events"]) >= 1 and float(fallen["slack_time_s"]) == pytest.approx(10.0)
    # The constant profile's abrupt stop at 150 s slackens the segment below the climber for
    # ~50 s (from 151.35 s at dt = 0.05 s; dt = 0.25 s resolves it, dt = 1 s leaves it at 0.05 N):
    # several 10 s outputs; the smooth start-stop profile does not slacken it.
    assert float(rows[names[0].name]["slack_time_s"]) >= 20.0 and float(rows[names[2].name]["slack_time_s"]) == 0.0
    assert short["residual_alpha_deg"] == "nan" and float(rows[names[0].name]["residual_alpha_deg"]) > 0

    # The same command again runs nothing and leaves every file as it was.
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("members/*/result.h5")}
    text = (out / "summary.csv").read_text()
    again = run(sweep_command(sweep_file, "-o", out, ranks=2))
    assert again.returncode == 3 and "(6 completed and 2 failed before, 0 to run)" in again.stdout, again.stdout
    assert "tts-petsc: [" not in again.stdout
    assert {p: p.stat().st_mtime_ns for p in out.glob("members/*/result.h5")} == stamps
    assert (out / "summary.csv").read_text() == text


@pytest.mark.timeout(600)
@pytest.mark.slow
@pytest.mark.mpi
def test_interrupted_sweep_leaves_a_consistent_summary_and_resumes_only_the_missing_members(tmp_path):
    """SIGTERM to the whole job (a batch system's time limit) once a member has finished: the
    running members stop after their current step, the summary holds what finished; the same
    command then runs exactly the members that had not completed."""
    sweep_file = write(tmp_path / "long.toml", f"""
scene = {q(CASE2)}
[set]
time.output = 10.0
time.dt = 0.25                    # slow enough that the 9,800 s member still runs when the signal comes
[grid]
time.end = [9800.0, 3000.0, 300.0, 300.25, 300.5, 300.75]
""")
    out = tmp_path / "out"
    proc = subprocess.Popen(sweep_command(sweep_file, "-o", out, ranks=2), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=program_env(), cwd=REPO, start_new_session=True)
    first = proc.stdout.readline()
    assert "6 to run" in first, first + proc.stderr.read()
    line = proc.stdout.readline()                       # the first member done (3000 s, on rank 1, at under a third of the 9,800 s one)
    assert line.startswith("tts-petsc: [1/6]"), line + proc.stderr.read()
    # SIGTERM to the ranks themselves, as a batch system signals its tasks: signalling mpiexec
    # too lets Open MPI SIGKILL ranks that are still finishing (no message, flaky on a busy machine).
    # (the ranks are mpiexec's children; a process a rank forks would match the pattern too)
    ranks = subprocess.run(["pgrep", "-P", str(proc.pid), "-f", "--", f"tts_petsc sweep {sweep_file}"],
                           capture_output=True, text=True).stdout.split()
    ranks = [int(pid) for pid in ranks]
    assert len(ranks) == 2, ranks
    for pid in ranks:
        os.kill(pid, signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode in (130, 1), stderr[-2000:]        # Open MPI reports 1 for a signalled job
    errors = our_errors(stderr, 2)
    assert len(errors) == 1 and "interrupted" in errors[0], stderr[-2000:]
    rows = summary_rows(out)
    completed = {name for name, row in rows.items() if row["status"] == "completed"}
    interrupted = {name for name, row in rows.items() if row["status"] == "interrupted"}
    assert "001_end=3000" in completed and "000_end=9800" in interrupted
    assert completed | interrupted == set(rows)
    for name in rows:
        with open_result(out / "members" / name / "result.h5") as f:
            assert f.attrs["status"] == rows[name]["status"]
    members = [m.name for m in load_sweep(sweep_file).members]
    missing = [name for name in members if name not in completed]
    stamps = {name: (out / "members" / name / "result.h5").stat().st_mtime_ns for name in completed}

    resumed = run(sweep_command(sweep_file, "-o", out, ranks=2))
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert f"{len(missing)} to run" in resumed.stdout
    ran = [line.split("] ")[1].split(":")[0] for line in resumed.stdout.splitlines() if line.startswith("tts-petsc: [")]
    assert sorted(ran) == sorted(missing)
    assert {name: (out / "members" / name / "result.h5").stat().st_mtime_ns for name in completed} == stamps
    rows = summary_rows(out)
    assert all(row["status"] == "completed" for row in rows.values()) and len(rows) == 6
    with open_result(out / "members" / "000_end=9800" / "result.h5") as f:
        assert f["time"][-1] == 9800.0 and f.attrs["status"] == "completed"


@pytest.mark.slow
@pytest.mark.mpi
def test_groups_of_two_ranks_run_each_member_on_both(tmp_path):
    """group_size = 2 on a 2-rank job: each member's 4 elements are split over the two ranks
    (mpi_size 2 in its result.h5) and its numbers are those of one rank to 1e-10."""
    sweep_file = write(tmp_path / "pair.toml", f"""
scene = {q(LIBRATION)}
group_size = 2
[grid]
initial.pitch_deg = [2.0, 4.0]
""")
    two = run(sweep_command(sweep_file, "-o", tmp_path / "two", "--quiet", ranks=2))
    assert two.returncode == 0, two.stderr[-2000:]
    one = run(sweep_command(sweep_file, "-o", tmp_path / "one", "--quiet", "--group-size", "1"))
    assert one.returncode == 0, one.stderr[-2000:]
    rows2, rows1 = summary_rows(tmp_path / "two"), summary_rows(tmp_path / "one")
    assert [r["ranks"] for r in rows2.values()] == ["2", "2"] and [r["ranks"] for r in rows1.values()] == ["1", "1"]
    for name in rows2:
        with h5py.File(tmp_path / "two" / "members" / name / "result.h5", "r") as a, \
                h5py.File(tmp_path / "one" / "members" / name / "result.h5", "r") as b:
            assert a.attrs["mpi_size"] == 2 and b.attrs["mpi_size"] == 1
            x, y = a["libration/alpha"][()], b["libration/alpha"][()]
            assert np.abs(x - y).max() <= 1e-10 * np.abs(y).max() and np.abs(y).max() > 1e-3
        for key in ("max_abs_alpha_deg", "tension_max_N", "residual_tether_alpha_deg"):
            assert float(rows2[name][key]) == pytest.approx(float(rows1[name][key]), rel=1e-10)


@pytest.mark.slow
def test_a_member_over_its_time_limit_fails_and_the_others_complete(tmp_path):
    sweep_file = write(tmp_path / "limit.toml", f"""
scene = {q(CASE2)}
member_time_limit = 1.0
[grid]
time.end = [9800.0, 20.0]
""")
    out = tmp_path / "out"
    done = run(sweep_command(sweep_file, "-o", out, "--quiet"))
    assert done.returncode == 3, done.stderr
    rows = summary_rows(out)
    assert rows["001_end=20"]["status"] == "completed"
    long = rows["000_end=9800"]
    assert long["status"] == "failed" and long["reason"].startswith("member time limit of 1 s wall reached at t = ")
    assert float(long["end_time_s"]) < 9800.0
    with open_result(out / "members" / "000_end=9800" / "result.h5") as f:
        assert f.attrs["status"] == "failed" and "member time limit" in f.attrs["reason"]
    # --retry-failed runs it again (with a limit that lets it finish: the flag wins over the file).
    again = run(sweep_command(sweep_file, "-o", out, "--quiet", "--retry-failed", "--member-time-limit", "300"))
    assert again.returncode == 0, again.stderr
    assert summary_rows(out)["000_end=9800"]["status"] == "completed"


# ---------------------------------------------------------------------------------------------
# A plot from a summary alone
# ---------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_plot_sweep_draws_lines_and_a_heat_map_from_the_summary(tmp_path):
    from tts_petsc.sweep.summary import write_summary
    rows = []
    for i, (speed, tau) in enumerate((s, t) for s in (1.0, 2.0, 4.0) for t in (0.1, 0.5)):
        rows.append({"index": i, "name": f"{i:03d}", "parameters": {"climbers.0.speed": speed, "climbers.0.tau": tau},
                     "status": "completed" if i != 3 else "failed", "reason": "", "group": 0, "ranks": 1,
                     "wall_time_s": 1.0, "end_time_s": 10.0, "steps": 10, "newton_iterations": 10, "step_retries": 0,
                     "remesh_events": 0, "figures": {"residual_tether_alpha_deg": speed / tau,
                                                     "max_abs_alpha_deg": [speed, 2 * speed]}})
    write_summary(tmp_path, rows, {"sweep": "synthetic", "fingerprint": "x"})
    script = REPO / "postprocess" / "plot_sweep.py"
    for args in (["residual_tether_alpha_deg", "--x", "climbers.0.speed"],
                 ["max_abs_alpha_deg.line1", "--x", "climbers.0.tau", "--y", "climbers.0.speed"]):
        figure = tmp_path / f"{len(args)}.png"
        done = subprocess.run([sys.executable, str(script), str(tmp_path / "summary.h5"), *args, "-o", str(figure)],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        assert figure.stat().st_size > 10_000 and "5 completed members" in done.stdout
    bad = subprocess.run([sys.executable, str(script), str(tmp_path / "summary.h5"), "nosuch", "--x", "climbers.0.tau"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "nosuch" in bad.stderr and "residual_tether_alpha_deg" in bad.stderr


@pytest.mark.slow
def test_shipped_sweeps_expand_to_valid_scenes():
    import importlib.util
    sweeps = REPO / "runs" / "sweeps"
    counts = {"cruise_tau": 15, "discretization": 4, "climbers": 13}
    for name, count in counts.items():
        sweep = load_sweep(sweeps / f"{name}.toml")
        assert len(sweep.members) == count
        scenes = [m.load_scene()[0] for m in sweep.members]            # none refused
        if name == "climbers":
            assert [len(s.climbers) for s in scenes] == [1] + [2] * 4 + [3] * 4 + [4] * 4
            assert all(sum(c.mass for c in s.climbers) == pytest.approx(100.0) for s in scenes)
        if name == "discretization":
            assert [s.tether.elements for s in scenes] == [2, 4, 10, 20] and sweep.samples[-1] == 9500.0
    spec = importlib.util.spec_from_file_location("make_climbers", sweeps / "make_climbers.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.sweep_text() == (sweeps / "climbers.toml").read_text()      # the file is the script's


def test_table_3_from_a_summary(tmp_path):
    """convergence_index.py --summary: R between members ordered by a parameter, at the samples."""
    from tts_petsc.sweep.summary import write_summary
    rows = []
    for i, (elements, x) in enumerate(((10, 1.01), (2, 1.0), (4, 1.001), (20, 1.0101))):
        rows.append({"index": i, "name": f"{i:03d}", "parameters": {}, "status": "completed", "reason": "",
                     "samples": {"time": [100.0, 2000.0], "climbers_position_orbital_m": [[[x * 1000.0, 0.0, 0.0]]] * 2,
                                 "alpha_deg": [[0.0, 0.0]] * 2, "beta_deg": [[0.0, 0.0]] * 2}})
        rows[-1]["parameters"]["label.elements"] = elements
    write_summary(tmp_path, rows, {"sweep": "t"})
    done = subprocess.run([sys.executable, str(REPO / "postprocess" / "convergence_index.py"), "--summary",
                           str(tmp_path / "summary.h5"), "--by", "label.elements"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].split() == ["Time", "(s)", "R[2,4]", "(%)", "R[4,10]", "(%)", "R[10,20]", "(%)"]
    assert [float(v) for v in lines[1].split()] == [100.0, 0.1, 0.899, 0.010]


def test_a_summary_that_cannot_be_written_stops_the_hand_out_with_exit_code_4(tmp_path, monkeypatch):
    """In-process, one rank: the second summary write fails (a full disk); no member starts after
    it, the records written so far stay, and the outcome is exit 4 with one line."""
    from mpi4py import MPI
    from tts_petsc.sweep import schedule
    sweep = load_sweep(write(tmp_path / "s.toml", f"scene = {q(CASE2)}\n[grid]\ntime.end = [3.0, 2.0, 1.0]\n"))
    real, calls = schedule.write_summary, []

    def failing(directory, rows, attributes):
        calls.append(len(rows))
        if len(calls) > 1:
            raise OSError(28, "No space left on device")
        real(directory, rows, attributes)

    monkeypatch.setattr(schedule, "write_summary", failing)
    runner = schedule.SweepRun(sweep, tmp_path / "out", MPI.COMM_WORLD, progress=False)
    assert "3 to run" in runner.plan()
    code, message = runner.run()
    assert code == 4 and "cannot write the summary" in message and "No space left" in message
    assert calls == [0, 1]
    records = sorted(p.parent.name for p in (tmp_path / "out" / "members").glob("*/member.json"))
    assert records == ["000_end=3"]                     # the longest first; the others never started


def test_sweep_files_figures_and_summaries_need_no_petsc():
    code = ("import sys; sys.modules['petsc4py'] = None; sys.modules['mpi4py'] = None\n"
            "import tts_petsc.sweep.spec, tts_petsc.sweep.figures, tts_petsc.sweep.summary\n"
            "try:\n    import tts_petsc.sweep.schedule\nexcept ImportError:\n    print('schedule needs petsc')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "schedule needs petsc"


@pytest.mark.slow
@pytest.mark.mpi
@pytest.mark.parametrize("where", ["rank0", "both"])
def test_an_internal_error_on_one_rank_of_a_group_ends_the_job_instead_of_hanging(tmp_path, where):
    """Groups of 2 ranks: a member whose run raises on rank 0 only leaves rank 1 waiting in a
    collective, so the job ends (exit 3, one line naming the member) instead of hanging; when
    both ranks raise, the member is recorded as failed and the sweep goes on (exit 3 too, a
    member failed; the other member completes)."""
    sweep_file = write(tmp_path / "bug.toml", f"""
scene = {q(LIBRATION)}
group_size = 2
[set]
time.end = 60.0
[grid]
initial.pitch_deg = [2.0, 4.0]
""")
    command = mpiexec(script("one_rank_bug.py", "3", where, "sweep", sweep_file, "-o", tmp_path / "out", "--quiet"))
    started = time.perf_counter()
    done = run(command, timeout=120)
    assert done.returncode == 3 or (where == "rank0" and done.returncode != 0), done.stderr[-2000:]
    assert time.perf_counter() - started < 100
    if where == "rank0":
        assert "on rank 0 only" in done.stderr and "run the same command again" in done.stderr, done.stderr[-2000:]
    else:
        rows = summary_rows(tmp_path / "out")
        assert sorted(r["status"] for r in rows.values()) == ["failed", "failed"]
        assert all("injected bug" in r["reason"] for r in rows.values())


@pytest.mark.slow
@pytest.mark.mpi
def test_a_full_disk_fails_each_member_with_its_reason_and_keeps_a_summary(small_disk):
    """4 members of 400 elements with an output every step on an 8 MiB disk, 2 ranks: each member
    that meets the full disk is recorded as failed with "disk full", the committed outputs of
    its result.h5 stay readable, the summary is written, and the job exits 3 with one line."""
    sweep_file = write(small_disk.parent / "full.toml", f"""
scene = {q(LIBRATION)}
[set]
time.output = 1.0
tether.elements = 400
[grid]
initial.pitch_deg = [1.0, 2.0, 3.0, 4.0]
""")
    out = small_disk / "out"
    done = run(sweep_command(sweep_file, "-o", out, "--quiet", ranks=2))
    assert done.returncode == 3, done.stderr[-2000:]
    errors = our_errors(done.stderr, 2)
    assert len(errors) == 1 and "failed" in errors[0], done.stderr[-2000:]
    rows = summary_rows(out)
    assert len(rows) == 4
    failed = [name for name, r in rows.items() if r["status"] == "failed"]
    assert failed and all("disk full" in rows[name]["reason"] for name in failed), rows
    for name in rows:
        path = out / "members" / name / "result.h5"
        if path.exists() and path.stat().st_size:
            with open_result(path) as f:
                if "time" in f:
                    t = f["time"][()]
                    assert np.all(np.diff(t) > 0) and np.all(np.isfinite(f["libration/alpha"][: len(t)]))
