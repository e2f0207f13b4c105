"""A corpus of bad inputs, each run through the program as a user runs it: every one must end with
exit code 2, exactly one line on stderr starting ``tts-petsc: error:`` that says what is wrong, no
traceback, and the output directory not created (or, if it existed, unchanged).  The
output-directory cases and a few others run again under ``mpiexec -n 2``: every rank must end
(within a timeout) with exit code 2 and the message printed once.

Each case is a scene (a dict edit of a small Case 2 scene, or raw TOML text), command-line
arguments, a fragment the message must contain, and optionally a set-up of the output directory.
The cases run as subprocesses, two at a time (about 0.6 s each).
"""
from __future__ import annotations

import copy
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pytest

from commands import ERROR, REPO, mpiexec, program_env
from scene_files import PAPER_CASE2, to_toml

BASE = copy.deepcopy(PAPER_CASE2)
BASE["time"] = {"end": 2.0, "dt": 1.0}
BASE["petsc"] = {"ts_type": "bdf", "ts_bdf_order": 2}


def edit(*changes):
    """BASE with ((section, key), value) changes; (section,) replaces or adds a section, a value
    of DELETE removes the key."""
    data = copy.deepcopy(BASE)
    for path, value in changes:
        table = data
        for part in path[:-1]:
            table = table[int(part)] if isinstance(table, list) else table.setdefault(part, {})
        if value is DELETE:
            del table[path[-1]]
        elif isinstance(table, list):
            table[int(path[-1])] = value
        else:
            table[path[-1]] = value
    return data


DELETE = object()
TEXT = to_toml(BASE)          # the base scene as TOML text, for text-level edits


@dataclass
class Case:
    id: str
    expect: str                                   # fragment of the one-line message
    scene: dict | str | None = None               # None: BASE; str: TOML text; "<missing>" etc.
    args: list = field(default_factory=list)      # after `run SCENE -o OUT --quiet`
    argv: list | None = None                      # the whole command line after `-m tts_petsc`
    output: Callable | None = None                # (case dir) -> (-o argument, paths to watch)
    mpi: bool = False                             # also under mpiexec -n 2


# -- output-directory set-ups: each returns the -o argument and the paths that must not change --


def _existing_result(d):
    out = d / "out"
    out.mkdir()
    (out / "result.h5").write_bytes(b"earlier result")
    return str(out), [out]


def _existing_file(d):
    (d / "file").write_text("not a directory")
    return str(d / "file"), [d / "file"]


def _result_is_directory(d):
    out = d / "out"
    (out / "result.h5").mkdir(parents=True)
    return str(out), [out]


def _xdmf_is_directory(d):
    out = d / "out"
    (out / "tether.xdmf").mkdir(parents=True)
    return str(out), [out]


def _result_dangling_link(d):
    out = d / "out"
    out.mkdir()
    (out / "result.h5").symlink_to(d / "nowhere" / "result.h5")
    return str(out), [out, d / "nowhere"]


def _result_link_to_file(d):
    out = d / "out"
    out.mkdir()
    (d / "precious.h5").write_bytes(b"someone else's data")
    (out / "result.h5").symlink_to(d / "precious.h5")
    return str(out), [out, d / "precious.h5"]


def _parent_is_file(d):
    (d / "file").write_text("x")
    return str(d / "file" / "out"), [d / "file"]


def _dangling_output_link(d):
    (d / "out").symlink_to(d / "nowhere")
    return str(d / "out"), [d / "out", d / "nowhere"]


def _empty_name(d):
    return "", [REPO / "result.h5", REPO / "tether.xdmf", REPO / "tether.h5"]


OUTPUT_CASES = [
    Case("o-empty", "the output directory name is empty", output=_empty_name, mpi=True),
    Case("o-is-file", "exists and is not a directory", output=_existing_file, mpi=True),
    Case("o-is-file-force", "exists and is not a directory", output=_existing_file,
         args=["--force"], mpi=True),
    Case("o-holds-result", "add --force to overwrite it", output=_existing_result, mpi=True),
    Case("o-result-is-dir", "exists and is not a regular file", output=_result_is_directory,
         args=["--force"], mpi=True),
    Case("o-xdmf-is-dir", "tether.xdmf exists and is not a regular file",
         output=_xdmf_is_directory, args=["--force"], mpi=True),
    Case("o-result-dangling-link", "is a dangling symbolic link", output=_result_dangling_link,
         args=["--force"], mpi=True),
    Case("o-result-link", "is a symbolic link", output=_result_link_to_file, args=["--force"],
         mpi=True),
    Case("o-parent-is-file", "is not a directory", output=_parent_is_file, mpi=True),
    Case("o-dangling-link", "a dangling symbolic link", output=_dangling_output_link, mpi=True),
]

ARGUMENT_CASES = [
    Case("no-arguments", "the following arguments are required: command", argv=[]),
    Case("run-without-output", "-o/--output", argv=["run", "SCENE"]),
    Case("unknown-flag", "unrecognized arguments: --forse", args=["--forse"], mpi=True),
    Case("bench-which", "invalid choice: 'case3'", argv=["bench", "case3"]),
    Case("missing-scene", "no such scene file", scene="<missing>"),
    Case("scene-is-directory", "cannot read the scene file", scene="<directory>"),
    Case("scene-not-utf8", "not UTF-8", scene=b"\xff\xfe\x00 binary"),
    Case("scene-empty", "main.mass: missing", scene=""),
]

TOML_CASES = [
    Case("duplicate-key", "not valid TOML", scene=TEXT.replace('"length" = 10000.0',
                                                              '"length" = 10000.0\nlength = 5')),
    Case("duplicate-table", "not valid TOML", scene=TEXT + '\n[tether]\nlength = 1.0\n'),
    Case("unterminated-string", "not valid TOML", scene=TEXT + '\nname = "oops\n'),
    Case("nan-length", "tether.length = nan", scene=TEXT.replace('"length" = 10000.0',
                                                                 '"length" = nan')),
    Case("inf-length", "tether.length = inf", scene=TEXT.replace('"length" = 10000.0',
                                                                 '"length" = inf')),
    Case("negative-mass", "main.mass = -1000.0", scene=edit((("main", "mass"), -1000.0))),
    Case("zero-mass", "sub.mass = 0", scene=edit((("sub", "mass"), 0))),
    Case("zero-climber-mass", "climbers[0].mass = 0.0",
         scene=edit((("climbers", "0", "mass"), 0.0))),
    Case("string-elements", "tether.elements = '2'", scene=edit((("tether", "elements"), "2"))),
    Case("zero-elements", "tether.elements = 0", scene=edit((("tether", "elements"), 0))),
    Case("float-elements", "tether.elements = 2.0", scene=edit((("tether", "elements"), 2.0))),
    Case("empty-climbers-table", "climbers = {}: must be an array of tables",
         scene=to_toml(edit((("climbers",), DELETE))) + "\n[climbers]\n"),
    Case("climbers-number", "climbers = 5", scene=edit((("climbers",), 5))),
    Case("climbers-numbers", "climbers[0] = 1: must be a table", scene=edit((("climbers",), [1, 2]))),
    Case("unknown-section", "orbitt", scene=edit((("orbitt",), {"radius": 7e6}))),
    Case("unknown-key", "did you mean 'length'", scene=edit((("tether", "lenght"), 1.0))),
    Case("missing-key", "climbers[0].speed: missing",
         scene=edit((("climbers", "0", "speed"), DELETE))),
    Case("petsc-array", "petsc.ts_type", scene=edit((("petsc", "ts_type"), ["bdf"]))),
    Case("petsc-dash", "without the leading dash", scene=edit((("petsc", "-ts_type"), "bdf"))),
    Case("petsc-space", "only letters, digits", scene=edit((("petsc", "ts type"), "bdf"))),
    Case("petsc-table", "must be a string, number or boolean",
         scene=TEXT + 'ts = { type = "bdf" }\n'),           # into [petsc], the last table
    Case("empty-name", "name = ''", scene=edit((("name",), ""))),
    Case("gravity-model", "gravity.model = 'flat'", scene=edit((("gravity", "model"), "flat"))),
    Case("strain-law", "tether.strain = 'hooke': must be one of 'green', 'engineering'",
         scene=edit((("tether", "strain"), "hooke"))),
    Case("zero-dt", "time.dt = 0", scene=edit((("time", "dt"), 0))),
    Case("dt-above-end", "time.dt = 5.0", scene=edit((("time", "dt"), 5.0))),
    Case("output-not-multiple", "must be a multiple of time.dt",
         scene=edit((("time", "output"), 2.5)), mpi=True),
    Case("direction", "climbers[0].direction = 'sideways'",
         scene=edit((("climbers", "0", "direction"), "sideways"))),
    Case("speed-above-wave", "axial wave speed", scene=edit((("climbers", "0", "speed"), 1e5))),
    Case("start-on-node", "strictly inside", scene=edit((("climbers", "0", "start"), 10000.0))),
    Case("start-1nm-from-sub", "from the sub satellite",
         scene=edit((("climbers", "0", "start"), 10000.0 - 1e-9))),
    Case("path-ends-on-main-remesh", "would vanish",
         scene=edit((("climbers", "0", "distance"), 9900.0), (("tether", "elements"), 10),
                    (("remesh",), {"standard_length": 1000.0, "max_length": 1650.0,
                                   "min_length": 490.0}))),
    Case("remesh-order", "remesh.standard_length",
         scene=edit((("remesh",), {"standard_length": 1000.0, "max_length": 900.0,
                                   "min_length": 490.0}))),
    Case("radius-1e10", "cannot be resolved", scene=edit((("orbit", "radius"), 1e10))),
    Case("radius-below-length", "must exceed the tether length",
         scene=edit((("orbit", "radius"), 5000.0))),
    Case("elements-1e7", "tether.elements = 10000000", scene=edit((("tether", "elements"), 10**7))),
    Case("tau-constant", "climbers[0].tau = 2.0", scene=edit((("climbers", "0", "tau"), 2.0))),
    Case("too-many-steps", "steps: at most 1e+09",
         scene=edit((("time",), {"end": 1e6, "dt": 1e-4}))),
]

TOLERANCE_CASES = [
    Case("tolerance-zero", "time.tolerance = 0: must be a finite positive number", args=["time.tolerance=0"]),
    Case("tolerance-negative", "time.tolerance = -1.0: must be a finite positive number",
         scene=edit((("time", "tolerance"), -1.0))),
    Case("tolerance-huge", "time.tolerance = 1000.0: must be from 1e-08 to 100 m", args=["time.tolerance=1e3"],
         mpi=True),
    Case("tolerance-tiny", "time.tolerance = 1e-10: must be from 1e-08 to 100 m", args=["time.tolerance=1e-10"]),
    Case("tolerance-text", "time.tolerance = 'fine': must be a finite positive number",
         scene=edit((("time", "tolerance"), "fine"))),
    Case("dt-max-alone", "time.dt_max = 5.0: is the largest adaptive step: set time.tolerance",
         args=["time.dt_max=5"]),
    Case("dt-max-below-dt", "time.dt_max = 0.5: must be at least time.dt = 1 s",
         args=["time.tolerance=0.01", "time.dt_max=0.5"]),
]

OVERRIDE_CASES = [
    Case("override-no-equals", "an override must be written section.key=value", args=["time.dt"]),
    Case("override-empty-part", "an override must be written", args=["time..dt=1"]),
    Case("override-climber-index", "valid indices are 0..0", args=["climbers.5.speed=2"]),
    Case("override-climber-name", "0-based index", args=["climbers.x.speed=2"]),
    Case("override-text", "tether.elements = 'two'", args=["tether.elements=two"]),
    Case("override-empty-value", "orbit.radius = ''", args=["orbit.radius="]),
    Case("override-section-scalar", "main = 5: must be a table", args=["main=5"]),
    Case("override-huge", "tether.length = inf", args=["tether.length=1e999"]),
    Case("override-unknown-section", "did you mean 'orbit'", args=["orbt.radius=7e6"], mpi=True),
]

OPTION_CASES = [
    Case("ts-type", "-ts_type nosuch: unknown TS type", args=["-ts_type", "nosuch"], mpi=True),
    Case("pc-type", "-pc_type nosuch: unknown PC type", args=["-pc_type", "nosuch"]),
    Case("bdf-order-9", "-ts_bdf_order 9", args=["-ts_bdf_order", "9"]),
    Case("atol-text", "-snes_atol abc", args=["-snes_atol", "abc"]),
    Case("atol-no-value", "-snes_atol: needs a value", args=["-snes_atol"]),
    Case("type-no-value", "-ksp_type: needs a value", args=["-ksp_type", "-snes_monitor"]),
    Case("scene-ts-type", "petsc.ts_type = 'nosuch'", args=["petsc.ts_type=nosuch"]),
    Case("ts-typo", "did you mean -ts_type?", args=["-ts_typo", "bdf"], mpi=True),
    Case("scene-ts-typo", "did you mean ts_type?", args=["petsc.ts_typo=bdf"]),
    Case("ts-dt", "set time.dt", args=["-ts_dt", "0.5"], mpi=True),
    Case("ts-max-time", "set time.end", args=["-ts_max_time", "10"]),
    Case("ts-max-steps", "set time.end or time.dt", args=["-ts_max_steps", "5"]),
    Case("exact-final-time", "-ts_exact_final_time interpolate",
         args=["-ts_exact_final_time", "interpolate"]),
    Case("adaptive", "-ts_adapt_type basic: error-controlled steps are switched on by the scene key "
         "time.tolerance", args=["-ts_adapt_type", "basic"], mpi=True),
    Case("adapt-dt-max-alone", "-ts_adapt_dt_max 5: an option of adaptive steps",
         args=["-ts_adapt_dt_max", "5"]),
    Case("ts-atol", "-ts_atol 1e-3: the error tolerance of adaptive steps is the scene's time.tolerance",
         args=["-ts_atol", "1e-3"]),
    Case("tolerance-theta", "-ts_type theta: time.tolerance (error-controlled steps) needs -ts_type bdf",
         args=["time.tolerance=0.01", "-ts_type", "theta"]),
    Case("tolerance-adapt-none", "-ts_adapt_type none: time.tolerance (error-controlled steps) needs an "
         "adaptor", args=["time.tolerance=0.01", "-ts_adapt_type", "none"]),
    Case("tolerance-dt-max-negative", "-ts_adapt_dt_max -1: must be a step length",
         args=["time.tolerance=0.01", "-ts_adapt_dt_max", "-1"]),
    Case("bdf-order-4", "not A-stable", args=["-ts_bdf_order", "4"]),
    Case("explicit-rk", "explicit method", args=["-ts_type", "rk"]),
    Case("arkimex", "not supported yet", args=["-ts_type", "arkimex"]),
    Case("max-it-negative", "-snes_max_it -1", args=["-snes_max_it", "-1"]),
    Case("rtol-2", "-snes_rtol 2", args=["-snes_rtol", "2"]),
    Case("solver-package", "solver package", args=["-pc_factor_mat_solver_type", "nosuch"]),
    Case("sub-solver-typo", "did you mean -fieldsplit_state_pc_type?",
         args=["-pc_type", "fieldsplit", "-fieldsplit_state_pc_typo", "lu"]),
    Case("options-file", "-options_file /no/such/file: no such file",
         args=["-options_file", "/no/such/file"]),
    Case("malloc-debug-value", "Unknown logical value: abc", args=["-malloc_debug", "abc"]),
    Case("log-view-folder", "folder /no/such/folder",
         args=["-log_view", ":/no/such/folder/log.txt"]),
    Case("scene-ts-dt", "petsc.ts_dt = '0.5'", args=["petsc.ts_dt=0.5"]),
]

CASES = OUTPUT_CASES + ARGUMENT_CASES + TOML_CASES + TOLERANCE_CASES + OVERRIDE_CASES + OPTION_CASES


def snapshot(paths):
    """What must not change: for each watched path, its tree (type, size, mtime, link target)."""
    state = {}
    for root in paths:
        root = Path(root)
        if not os.path.lexists(root):
            state[str(root)] = None
            continue
        entries = [root] + (sorted(root.rglob("*")) if root.is_dir() and not root.is_symlink() else [])
        for p in entries:
            st = os.lstat(p)
            state[str(p)] = (st.st_mode, st.st_size, st.st_mtime_ns,
                             os.readlink(p) if p.is_symlink() else None)
    return state


def prepare(case, directory):
    """Write the case's scene and output set-up under ``directory``; return the command (after
    the interpreter) and the watched paths."""
    directory.mkdir(parents=True)
    scene = directory / "scene.toml"
    if case.scene is None:
        scene.write_text(to_toml(BASE))
    elif case.scene == "<missing>":
        scene = directory / "missing.toml"
    elif case.scene == "<directory>":
        scene = directory / "scene_dir.toml"
        scene.mkdir()
    elif isinstance(case.scene, bytes):
        scene.write_bytes(case.scene)
    elif isinstance(case.scene, str):
        scene.write_text(case.scene)
    else:
        scene.write_text(to_toml(case.scene))
    if case.output is not None:
        out, watched = case.output(directory)
    else:
        out, watched = str(directory / "out"), [directory / "out"]
    if case.argv is not None:
        command = [part.replace("SCENE", str(scene)) for part in case.argv]
    else:
        command = ["run", str(scene), "-o", out, "--quiet", *case.args]
    return ["-m", "tts_petsc", *command], watched


def check(case, directory, ranks):
    """Run one case; return a list of what went wrong (empty if the case behaved)."""
    command, watched = prepare(case, directory)
    before = snapshot(watched)
    argv = mpiexec([sys.executable, *command], ranks)
    try:
        proc = subprocess.run(argv, cwd=REPO, env=program_env(), capture_output=True, text=True,
                              timeout=60)
    except subprocess.TimeoutExpired:
        return [f"{case.id}: did not end within 60 s (a rank left waiting?)"]
    problems = []
    errors = [line for line in proc.stderr.splitlines() if line.startswith(ERROR)]
    if proc.returncode != 2:
        problems.append(f"exit code {proc.returncode}, not 2")
    if ranks == 1 and len(proc.stderr.splitlines()) != 1:
        problems.append(f"{len(proc.stderr.splitlines())} lines on stderr, not 1")
    if len(errors) != 1:
        problems.append(f"{len(errors)} '{ERROR}' lines, not 1")
    elif case.expect not in errors[0]:
        problems.append(f"message lacks {case.expect!r}")
    if "Traceback" in proc.stdout + proc.stderr or "PETSC ERROR" in proc.stdout + proc.stderr:
        problems.append("a traceback or PETSc error stack was printed")
    if snapshot(watched) != before:
        problems.append("the output directory (or a watched file) changed")
    if problems:
        return [f"{case.id} ({ranks} rank(s)): {'; '.join(problems)}\n    stderr: "
                f"{proc.stderr.strip()[:600]}"]
    return []


def run_all(cases, tmp_path, ranks):
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = pool.map(lambda c: check(c, tmp_path / c.id, ranks), cases)
        return [problem for found in results for problem in found]


def test_corpus_is_large_and_unique():
    assert len(CASES) >= 50
    assert len({c.id for c in CASES}) == len(CASES)


@pytest.mark.timeout(600)
@pytest.mark.slow
def test_every_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path):
    problems = run_all(CASES, tmp_path, 1)
    assert not problems, f"{len(problems)} of {len(CASES)} cases misbehaved:\n" + "\n".join(problems)


@pytest.mark.slow
@pytest.mark.mpi
def test_refusals_end_every_rank_with_the_message_once(tmp_path):
    cases = [c for c in CASES if c.mpi]
    assert len(cases) >= 15
    problems = run_all(cases, tmp_path, 2)
    assert not problems, f"{len(problems)} of {len(cases)} cases misbehaved under mpiexec -n 2:\n" \
        + "\n".join(problems)
