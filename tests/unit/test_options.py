"""PETSc options are as strict as scene keys (`tts_petsc.options`): bad values, options no solver
object reads, and options that contradict the scene raise `OptionsError` with one line naming the
option, its value and what is allowed, before a run starts; the command line turns that into exit
code 2 without PETSc's error stack."""

import subprocess
import sys

import numpy as np
import pytest
from petsc4py import PETSc

from commands import CASE2 as CASE2_FILE, REPO, run_program
from scenes import CASE2, make_scene
from tts_petsc import options as petsc_options, options_unused
from tts_petsc.driver import Simulation
from tts_petsc.options import OptionsError



@pytest.fixture
def options():
    """The process-wide options database, restored after the test."""
    opts = PETSc.Options()
    saved = opts.getAll()
    yield opts
    for key in opts.getAll():
        if key not in saved:
            opts.delValue(key)
    for key, value in saved.items():
        opts.setValue(key, value)


def with_petsc(**table):
    return make_scene(petsc=table, time={"end": 3.0, "dt": 1.0})


def refusal(options, command_line, scene=None, capfd=None):
    """The one-line OptionsError of Simulation(scene) with ``command_line`` in the database."""
    for key, value in command_line.items():
        options.setValue(key, value)
    with pytest.raises(OptionsError) as info:
        Simulation(scene or make_scene(time={"end": 3.0, "dt": 1.0}))
    message = str(info.value)
    assert "\n" not in message and message.strip() == message
    if capfd is not None:
        out, err = capfd.readouterr()
        assert "PETSC ERROR" not in out + err and "Traceback" not in out + err
    return message


def assert_accepted(options, command_line, scene=None):
    for key, value in command_line.items():
        options.setValue(key, value)
    sim = Simulation(scene or make_scene(time={"end": 3.0, "dt": 1.0}))
    sim.ts.destroy()


# --------------------------------------------------------------------------------------------
# 1. Values PETSc would refuse with a traceback (or run with silently)
# --------------------------------------------------------------------------------------------

BAD_VALUES = {
    # id: (options, fragments of the message)
    "ts_type": ({"ts_type": "nosuch"}, ["-ts_type nosuch", "unknown TS type", "beuler", "bdf",
                                        "theta", "cn", "PETSc's TS types"]),
    "pc_type": ({"pc_type": "nosuch"}, ["-pc_type nosuch", "unknown PC type", "lu, mat"]),
    "pc_type_close": ({"pc_type": "lu_"}, ["did you mean 'lu'?"]),
    "snes_type": ({"snes_type": "newton"}, ["-snes_type newton", "unknown SNES type",
                                            "newtonls"]),
    "ksp_type": ({"ksp_type": "nosuch"}, ["-ksp_type nosuch", "gmres"]),
    "line_search": ({"snes_linesearch_type": "nosuch"}, ["line search", "bt"]),
    "sub_pc_type": ({"pc_type": "redundant", "redundant_pc_type": "nosuch"},
                    ["-redundant_pc_type nosuch", "unknown PC type"]),
    "bdf_order_9": ({"ts_type": "bdf", "ts_bdf_order": "9"}, ["-ts_bdf_order 9", "1 or 2"]),
    "bdf_order_text": ({"ts_type": "bdf", "ts_bdf_order": "x"}, ["-ts_bdf_order x"]),
    "atol_text": ({"snes_atol": "abc"}, ["-snes_atol abc", "non-negative number"]),
    "atol_no_value": ({"snes_atol": None}, ["-snes_atol:", "needs a value"]),
    "type_no_value": ({"ts_type": None}, ["-ts_type:", "needs a value"]),
    "type_empty": ({"pc_type": ""}, ["needs a value"]),
    "max_it_negative": ({"snes_max_it": "-1"}, ["-snes_max_it -1", "integer >= 1"]),
    "max_it_float": ({"snes_max_it": "1.5"}, ["-snes_max_it 1.5", "integer >= 1"]),
    "rtol_2": ({"snes_rtol": "2"}, ["-snes_rtol 2", "below 1"]),
    "ksp_rtol_negative": ({"ksp_rtol": "-1"}, ["-ksp_rtol -1"]),
    "stol_nan": ({"snes_stol": "nan"}, ["-snes_stol nan"]),
    "solver_package": ({"pc_factor_mat_solver_type": "nosuch"},
                       ["-pc_factor_mat_solver_type nosuch", "solver package", "petsc"]),
    "viewer_folder": ({"ts_view": ":/no/such/folder/ts.txt"}, ["folder /no/such/folder"]),
    # PETSc's own refusal, reduced to its reason: the lag -1 cannot come from options.
    "petsc_refuses": ({"snes_lag_preconditioner": "-1"},
                      ["-snes_lag_preconditioner -1: PETSc refused it: Cannot set the lag to -1"]),
}


@pytest.mark.parametrize("case", sorted(BAD_VALUES))
def test_bad_value_is_refused_naming_option_and_allowed_values(options, capfd, case):
    command_line, fragments = BAD_VALUES[case]
    message = refusal(options, command_line, capfd=capfd)
    for fragment in fragments:
        assert fragment in message, message


def test_bad_value_from_the_scene_names_the_scene_key(options):
    message = refusal(options, {}, with_petsc(ts_type="nosuch"))
    assert message.startswith("petsc.ts_type = 'nosuch' (the scene's [petsc] table): unknown TS type")


def test_command_line_value_wins_over_the_scene_in_the_message(options):
    message = refusal(options, {"ts_type": "nosuch"}, with_petsc(ts_type="bdf"))
    assert message.startswith("-ts_type nosuch:")


# --------------------------------------------------------------------------------------------
# 2. Options that no solver object read
# --------------------------------------------------------------------------------------------


def test_mistyped_option_is_refused_with_the_closest_name(options):
    message = refusal(options, {"ts_typo": "bdf"})
    assert message.startswith("-ts_typo bdf: no solver object read this option (did you mean "
                              "-ts_type?)")
    assert "TS beuler, SNES newtonls, KSP preonly, PC lu" in message
    assert "--allow-unused-options" in message


def test_mistyped_scene_option_is_refused_with_the_way_to_drop_it(options):
    message = refusal(options, {}, with_petsc(ts_typo="bdf"))
    assert message.startswith("petsc.ts_typo = 'bdf' (the scene's [petsc] table): no solver "
                              "object read this option (did you mean ts_type?)")
    assert "petsc.ts_typo=false" in message


def test_mistyped_sub_solver_option_gets_the_prefixed_name(options):
    message = refusal(options, {"pc_type": "fieldsplit", "fieldsplit_state_pc_typo": "lu"})
    assert "did you mean -fieldsplit_state_pc_type?" in message


def test_option_of_a_type_not_in_use_is_refused(options):
    message = refusal(options, {"ts_type": "bdf", "ts_theta_theta": "0.5"})
    assert message.startswith("-ts_theta_theta 0.5: no solver object read this option")
    assert "TS bdf" in message


def test_all_unused_options_are_named(options):
    message = refusal(options, {"ts_typo": "bdf", "snes_monitr": None, "ksp_typo": "x"})
    assert "; also unused: " in message
    for shown in ("-ts_typo bdf", "-snes_monitr", "-ksp_typo x"):
        assert shown in message


def test_allow_unused_options_switches_the_check_off(options):
    assert_accepted(options, {"ts_typo": "bdf", petsc_options.ALLOW_UNUSED: None})


def test_scene_option_of_a_type_the_command_line_replaced_is_a_note(options, capfd):
    options_unused._noted.clear()              # printed once per process: earlier tests may have seen it
    assert_accepted(options, {"ts_type": "beuler"}, with_petsc(ts_type="bdf", ts_bdf_order=2))
    out, _ = capfd.readouterr()
    assert "note: petsc.ts_bdf_order = '2' (the scene's [petsc] table)" in out


@pytest.mark.parametrize("names", [
    ("log_view", "log_view_memory", "options_left", "options_view", "malloc_debug", "malloc_dump",
     "info", "on_error_abort", "help"),
    ("ts_view", "ts_view_pre", "snes_view", "snes_view_pre", "ksp_view", "ksp_view_pre",
     "snes_converged_reason", "ksp_converged_reason", "snes_test_jacobian",
     "snes_test_jacobian_view", "mat_view", "vec_view", "dm_view"),
])
def test_options_read_outside_the_set_up_are_not_refused(names):
    # Program-level options (read at PetscInitialize / PetscFinalize), viewers and the Jacobian
    # test (read during or after the solve): the allow-list.  (In-process they would change
    # what later tests print, so the list is checked, not the database.)
    for name in names:
        assert options_unused.read_elsewhere(name), name
    for typo in ("ts_vieww", "log_veiw", "malloc_debg", "snes_monitr", "ts_typo", "on_error"):
        assert not options_unused.read_elsewhere(typo), typo


def test_types_petsc4py_does_not_list_are_left_to_petsc(options):
    # Registered in PETSc 3.18, missing from petsc4py's SNES.Type: PETSc decides, not a list.
    assert_accepted(options, {"snes_type": "newtontrdc"})


@pytest.mark.skipif(PETSc.Sys.hasExternalPackage("spai"), reason="this PETSc has SPAI")
def test_type_of_a_missing_package_says_so(options):
    message = refusal(options, {"pc_type": "spai"})
    assert message.startswith("-pc_type spai: this PETSc was built without the PC type 'spai'")


def test_options_read_by_the_objects_count_as_read(options):
    assert_accepted(options, {"ts_monitor": None, "snes_monitor": None, "ksp_monitor": None,
                       "snes_lag_jacobian": "2", "snes_ksp_ew": None,
                       "pc_factor_mat_ordering_type": "nd", "ts_max_snes_failures": "2"})


def test_scene_options_of_sub_solvers_are_applied(options):
    """Sub-solvers are configured while the scene's [petsc] table is in the database (the driver
    removes it after create_ts); before, their options were dropped without a word."""
    scene = with_petsc(pc_type="fieldsplit", pc_fieldsplit_type="schur",
                       pc_fieldsplit_schur_fact_type="full", fieldsplit_state_pc_type="lu",
                       fieldsplit_multiplier_pc_type="none", ksp_type="gmres", ksp_rtol=1e-14)
    sim = Simulation(scene)
    assert "fieldsplit_state_pc_type" not in PETSc.Options().getAll()   # removed by the driver
    result = sim.run(None, progress=False)
    assert result.status == "completed"
    state, multiplier = sim.ts.getSNES().getKSP().getPC().getFieldSplitSubKSP()
    assert (state.getPC().getType(), multiplier.getPC().getType()) == ("lu", "none")
    sim.ts.destroy()


def test_stand_in_set_up_changes_no_number(options):
    """A preconditioner set up on the stand-in operator first (because a sub-solver option was
    given) gives bit-identical outputs."""
    runs = []
    for command_line in ({"pc_type": "redundant"}, {"pc_type": "redundant", "redundant_pc_type": "lu"}):
        for key, value in command_line.items():
            options.setValue(key, value)
        result = Simulation(make_scene(time={"end": 20.0, "dt": 1.0})).run(None, keep_rows=True)
        runs.append([f["libration/alpha"] for f in result.rows])
        for key in command_line:
            options.delValue(key)
    assert np.array_equal(runs[0], runs[1])


def test_suggestions():
    assert options_unused._suggest("ts_typo", {"ts_type", "ts_dt"}) == "ts_type"
    sub = {"redundant_": ("ksp_", "pc_")}
    assert options_unused._suggest("redundant_pc_typo", {"pc_type"}, sub) == "redundant_pc_type"
    assert options_unused._suggest("zzzz", {"pc_type"}) is None


@pytest.mark.parametrize("typo, made_up", [("mat_typ", "mat_ts_type"), ("dm_vec_tpye", "dm_vec_ts_type"),
                                           ("pc_factor_mat_ordering_tpye", "pc_factor_mat_ordering_ts_type")])
def test_suggestions_are_real_option_names(options, typo, made_up):
    """'did you mean' put any prefix of the typo on a known name: -mat_typ got -mat_ts_type, an
    option that does not exist.  A suggestion is a name PETSc knows, or a sub-solver's prefix in
    use on a name of its kind."""
    message = refusal(options, {typo: "x"})
    assert made_up not in message, message
    if "did you mean" in message:
        suggested = message.split("did you mean -")[1].split("?")[0]
        real = options_unused._help_option_names() | set(petsc_options.DEFAULTS) | set(petsc_options.SERIAL_DEFAULTS)
        assert suggested in real, suggested


def test_a_sub_solver_prefix_not_in_use_is_not_suggested(options):
    message = refusal(options, {"redundant_pc_typo": "lu"})        # PC lu: no redundant_ solver
    assert "redundant_pc_type" not in message, message
    message = refusal(options, {"pc_type": "redundant", "redundant_pc_typo": "lu"})
    assert "did you mean -redundant_pc_type?" in message, message


@pytest.mark.parametrize("snes_type", ["nrichardson", "anderson", "ngmres", "ncg"])
def test_the_codes_own_defaults_never_cause_a_refusal(options, snes_type):
    """A nonlinear solver without a linear solve reads no PC options: the default LU and its
    ordering (-pc_factor_mat_ordering_type natural, the code's) were refused as unused."""
    assert_accepted(options, {"snes_type": snes_type})


def test_a_value_with_a_space_names_its_true_source(options):
    """The message compared values without the space: a command-line ' bdf' under a scene's
    'bdf' was blamed on the scene, a scene's ' bdf' on the command line."""
    message = refusal(options, {"ts_type": " bdf"}, with_petsc(ts_type="bdf"))
    assert message.startswith("-ts_type ' bdf': the value has a space"), message
    options.delValue("ts_type")
    message = refusal(options, {}, with_petsc(ts_type=" bdf"))
    assert message.startswith("petsc.ts_type = ' bdf' (the scene's [petsc] table): the value has a space"), message
    assert "write 'bdf'" in message


def test_a_boolean_type_in_the_scene_is_refused_as_written():
    """ts_type = true was shown as petsc.ts_type = '' (needs a value)."""
    from tts_petsc.scene import SceneError
    with pytest.raises(SceneError) as info:
        with_petsc(ts_type=True)
    assert str(info.value).startswith("petsc.ts_type = true: names a type"), str(info.value)


# --------------------------------------------------------------------------------------------
# 3. Options that contradict the scene, and integrators this DAE cannot use
# --------------------------------------------------------------------------------------------

CONTRADICTIONS = {
    "ts_max_time": ({"ts_max_time": "5"}, "set time.end"),
    "ts_final_time": ({"ts_final_time": "5"}, "set time.end"),
    "ts_max_steps": ({"ts_max_steps": "3"}, "set time.end or time.dt"),
    "ts_run_steps": ({"ts_run_steps": "3"}, "set time.end or time.dt"),
    "ts_dt": ({"ts_dt": "0.5"}, "set time.dt"),
    "ts_time_step": ({"ts_time_step": "0.5"}, "set time.dt"),
    "ts_init_time": ({"ts_init_time": "1"}, "starts at t = 0"),
    "ts_exact_final_time": ({"ts_exact_final_time": "interpolate"}, "set time.end"),
    "adapt_basic": ({"ts_adapt_type": "basic"}, "switched on by the scene key time.tolerance"),
    "adapt_dsp": ({"ts_adapt_type": "dsp"}, "set it, e.g. time.tolerance=1e-3"),
    "adapt_dt_max": ({"ts_adapt_dt_max": "5"}, "which the scene key time.tolerance switches on"),
    "ts_rtol": ({"ts_rtol": "1e-4"}, "is the scene's time.tolerance"),
    "ts_atol": ({"ts_atol": "1e-4"}, "is the scene's time.tolerance"),
    "bdf_3": ({"ts_type": "bdf", "ts_bdf_order": "3"}, "not A-stable"),
    "bdf_6": ({"ts_type": "bdf", "ts_bdf_order": "6"}, "not A-stable"),
    "theta_0.3": ({"ts_type": "theta", "ts_theta_theta": "0.3"}, "not A-stable"),
    "theta_2": ({"ts_type": "theta", "ts_theta_theta": "2"}, "0.5 (implicit midpoint) to 1"),
    "rosw": ({"ts_type": "rosw"}, "not supported yet"),
    "arkimex": ({"ts_type": "arkimex"}, "not supported yet"),
    "rk": ({"ts_type": "rk"}, "explicit method"),
    "euler": ({"ts_type": "euler"}, "explicit method"),
    "ssp": ({"ts_type": "ssp"}, "explicit method"),
    "pseudo": ({"ts_type": "pseudo"}, "steady state"),
    "alpha2": ({"ts_type": "alpha2"}, "second-order"),
}


@pytest.mark.parametrize("case", sorted(CONTRADICTIONS))
def test_option_contradicting_the_scene_is_refused(options, case):
    command_line, fragment = CONTRADICTIONS[case]
    message = refusal(options, command_line)
    name = next(iter(command_line)) if len(command_line) == 1 else list(command_line)[-1]
    assert message.startswith(f"-{name} {command_line[name]}:"), message
    assert fragment in message, message


def test_contradiction_from_the_scene_names_the_scene_key(options):
    message = refusal(options, {}, with_petsc(ts_dt=0.5))
    assert message.startswith("petsc.ts_dt = '0.5' (the scene's [petsc] table): the time step "
                              "is the scene's time.dt")


@pytest.mark.parametrize("command_line", [
    {"ts_type": "beuler"}, {"ts_type": "bdf", "ts_bdf_order": "1"},
    {"ts_type": "bdf", "ts_bdf_order": "2"}, {"ts_type": "theta", "ts_theta_theta": "0.5"},
    {"ts_type": "theta", "ts_theta_theta": "1"}, {"ts_type": "cn"}, {"ts_adapt_type": "none"},
])
def test_supported_integrators_are_accepted(options, command_line):
    assert_accepted(options, command_line)


# --------------------------------------------------------------------------------------------
# The command line: exit 2, one line, no traceback, nothing written
# --------------------------------------------------------------------------------------------


def run_cli(tmp_path, *extra, ranks=1):
    return run_program(CASE2_FILE, "-o", tmp_path / "out", "--quiet", "time.end=3", *extra, ranks=ranks)


@pytest.mark.slow
@pytest.mark.parametrize("extra, fragment", [
    (["-ts_type", "nosuch"], "-ts_type nosuch: unknown TS type"),
    (["petsc.ts_type=nosuch"], "petsc.ts_type = 'nosuch'"),
    (["-ts_typo", "bdf"], "did you mean -ts_type?"),
    (["petsc.ts_typo=bdf"], "did you mean ts_type?"),
    (["-ts_dt", "0.5"], "set time.dt"),
    (["-ts_bdf_order", "3"], "not A-stable"),
    (["-snes_lag_preconditioner", "-1"], "PETSc refused it"),
    (["-malloc_debug", "abc"], "PETSc could not start with the options -malloc_debug abc: "
                               "Unknown logical value: abc"),
    (["-log_view", ":/no/such/folder/log.txt"], "folder /no/such/folder"),
])
def test_cli_refuses_with_one_line_and_exit_2(tmp_path, extra, fragment):
    proc = run_cli(tmp_path, *extra)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("tts-petsc: error: "), proc.stderr
    assert fragment in lines[0]
    assert "Traceback" not in proc.stdout + proc.stderr and "PETSC ERROR" not in proc.stdout
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_cli_accepts_program_options_and_viewers(tmp_path):
    log = tmp_path / "log.txt"
    proc = run_cli(tmp_path, "-log_view", f":{log}", "-options_left", "0", "-on_error_abort",
                   "-info", f":{tmp_path / 'info.txt'}", "-ts_view", f":{tmp_path / 'ts.txt'}",
                   "-snes_converged_reason", f":{tmp_path / 'reason.txt'}",
                   "-ksp_converged_reason", f":{tmp_path / 'ksp.txt'}", "-snes_monitor",
                   "-ts_monitor", "-snes_test_jacobian")
    assert proc.returncode == 0, proc.stderr
    assert "Performance Summary" in log.read_text() and (tmp_path / "ts.txt").exists()


@pytest.mark.slow
def test_cli_scene_viewers_read_during_the_solve_apply(tmp_path):
    """A scene's petsc.snes_converged_reason is read at every Newton solve: it was removed with
    the set-up's layers and never printed; it stays until the run ends."""
    proc = run_cli(tmp_path, "petsc.snes_converged_reason=true")
    assert proc.returncode == 0, proc.stderr
    assert "Nonlinear solve converged due to" in proc.stdout, proc.stdout


def test_cli_allow_unused_options(tmp_path):
    proc = run_cli(tmp_path, "-ts_typo", "bdf", "--allow-unused-options")
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "out" / "result.h5").exists()


@pytest.mark.slow
@pytest.mark.mpi
@pytest.mark.parametrize("extra, fragment", [
    (["-ts_type", " bdf"], "-ts_type ' bdf': the value has a space before or after it"),
    (["petsc.ts_type= bdf"], "petsc.ts_type = ' bdf' (the scene's [petsc] table): the value has a space"),
    (["petsc.ts_type=true"], "petsc.ts_type = true: names a type"),
])
def test_option_messages_end_both_ranks_with_one_line(tmp_path, extra, fragment):
    proc = run_cli(tmp_path, *extra, ranks=2)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("tts-petsc: error")]
    assert len(lines) == 1 and fragment in lines[0], proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------------
# The options prefix: runs in one process do not see each other's options
# --------------------------------------------------------------------------------------------


def _run_entries():
    """Options of prefixed runs (tts<N>_*) in the global database."""
    import re
    return {k: v for k, v in PETSc.Options().getAll().items() if re.match(r"tts\d+_", k)}


def _solvers(sim):
    snes = sim.ts.getSNES()
    ksp = snes.getKSP()
    return {"prefix": sim.ts.getOptionsPrefix(), "ksp_prefix": ksp.getOptionsPrefix(), "ksp_type": ksp.getType(),
            "pc_type": ksp.getPC().getType(), "snes_rtol": snes.getTolerances()[0]}


def test_two_runs_in_one_process_see_only_their_own_options(options):
    """Each Simulation's solvers read their options under a prefix of their own, read back from
    the PETSc objects; neither leaves an option in the global database."""
    before = dict(options.getAll())
    scene = make_scene(time={"end": 2.0, "dt": 1.0})
    a = Simulation(scene, options={"ksp_type": "gmres", "pc_type": "ilu"})
    b = Simulation(scene, options={"snes_rtol": 1e-8})
    assert options.getAll() == before and not _run_entries()
    a.ts.setFromOptions()                 # again, now that b's options were set up: still a's own
    b.ts.setFromOptions()
    got_a, got_b = _solvers(a), _solvers(b)
    assert got_a["prefix"] != got_b["prefix"] and got_a["prefix"] and got_b["prefix"]
    assert got_a["ksp_prefix"] == got_a["prefix"]                   # the SNES, KSP, PC inherit it
    assert (got_a["ksp_type"], got_a["pc_type"], got_a["snes_rtol"]) == ("gmres", "ilu", 1e-11)
    assert (got_b["ksp_type"], got_b["pc_type"], got_b["snes_rtol"]) == ("preonly", "lu", 1e-8)
    for sim in (a, b):
        assert sim.run(None).status == "completed"
    assert options.getAll() == before and not _run_entries()
    a.ts.destroy()
    b.ts.destroy()


def test_command_line_options_reach_api_runs_below_their_own(options):
    """An unprefixed option (the command line's, or petsc4py.init's) reaches every run, copied
    under its prefix; a run's options= win over it; an option with a run's prefix reaches that
    run only.  The global option is left as it was."""
    options.setValue("snes_rtol", "1e-9")
    options.setValue("tts999_ksp_type", "gmres")
    scene = make_scene(time={"end": 2.0, "dt": 1.0})
    plain = Simulation(scene)
    own = Simulation(scene, options={"snes_rtol": "1e-7"})
    mine = Simulation(scene, prefix="tts999_")
    assert _solvers(plain)["snes_rtol"] == 1e-9 and _solvers(own)["snes_rtol"] == 1e-7
    assert _solvers(mine)["snes_rtol"] == 1e-9 and _solvers(mine)["ksp_type"] == "gmres"
    assert _solvers(plain)["ksp_type"] == _solvers(own)["ksp_type"] == "preonly"
    assert plain.options["snes_rtol"] == "1e-9"                   # the options in force, for provenance
    assert options.getString("snes_rtol") == "1e-9"
    assert set(_run_entries()) == {"tts999_ksp_type"}             # the user's own, untouched
    for sim in (plain, own, mine):
        sim.ts.destroy()


def test_checks_name_options_as_written_under_a_prefix(options):
    """A typo, a bad value, and an option with a run's prefix are refused naming the option as
    the user wrote it (the run's prefix is not shown for options given without it)."""
    message = refusal(options, {"ksp_typo": "x"})
    assert message.startswith("-ksp_typo x: no solver object read this option"), message
    options.delValue("ksp_typo")
    with pytest.raises(OptionsError) as info:
        Simulation(make_scene(time={"end": 3.0, "dt": 1.0}), options={"snes_rtol": "2"})
    assert str(info.value).startswith("-snes_rtol 2: must be a relative tolerance"), str(info.value)
    options.setValue("tts998_ksp_typo", "x")
    with pytest.raises(OptionsError) as info:
        Simulation(make_scene(time={"end": 3.0, "dt": 1.0}), prefix="tts998_")
    assert str(info.value).startswith("-tts998_ksp_typo x: no solver object read this option"), str(info.value)
    Simulation(make_scene(time={"end": 3.0, "dt": 1.0})).ts.destroy()   # another run: not its option
    assert not {k for k in _run_entries() if not k.startswith("tts998_")}


def test_options_read_during_the_solve_reach_an_api_run_until_it_ends(options, capfd):
    """-ksp_converged_reason is read at every linear solve: given in options= it was removed
    with the set-up's layers and never printed; under the run's prefix it stays for the run and
    is removed when the Simulation goes."""
    import gc
    sim = Simulation(make_scene(time={"end": 1.0, "dt": 1.0}), options={"ksp_converged_reason": True})
    prefix = sim.options_prefix
    assert sim.run(None).status == "completed"
    out, _ = capfd.readouterr()
    assert f"Linear {prefix} solve converged due to" in out
    assert set(_run_entries()) == {prefix + "ksp_converged_reason"}
    sim.ts.destroy()
    del sim
    gc.collect()
    assert not _run_entries()


def test_adaptor_longest_step_is_set_on_the_object_and_read_back(options):
    """time.dt_max is set on the TSAdapt (no option string); -ts_adapt_dt_max overrides it."""
    from tts_petsc import petsc_shim
    scene = make_scene(time={"end": 3.0, "dt": 1.0, "tolerance": 1e-3, "dt_max": 2.5})
    sim = Simulation(scene)
    assert petsc_shim.adapt_step_limits(sim.ts)[1] == 2.5 and sim.options["ts_adapt_dt_max"] == "2.5"
    sim.ts.destroy()
    sim = Simulation(scene, options={"ts_adapt_dt_max": "1.5"})
    assert petsc_shim.adapt_step_limits(sim.ts)[1] == 1.5 and sim.planner is not None
    assert sim.options["ts_adapt_dt_max"] == "1.5"
    sim.ts.destroy()


def test_values_in_use_are_read_back_from_the_objects(options):
    """The driver reads the BDF order and a redundant PC's inner type from the PETSc objects
    (petsc_shim), not from the options' text."""
    from tts_petsc import petsc_shim
    sim = Simulation(make_scene(time={"end": 1.0, "dt": 1.0}),
                     options={"ts_type": "bdf", "ts_bdf_order": "1", "pc_type": "redundant",
                              "redundant_pc_type": "cholesky"})
    assert petsc_shim.bdf_order(sim.ts) == 1
    sim.ts.getSNES().getKSP().setUp()
    assert petsc_shim.redundant_pc_type(sim.ts.getSNES().getKSP().getPC()) == "cholesky"
    assert petsc_shim.redundant_pc_type(PETSc.PC().create()) is None
    sim.ts.destroy()


def test_program_level_options_are_checked_for_api_runs_too(options):
    """-log_view's file is PETSc's, not copied under a run's prefix; its folder is still checked."""
    message = refusal(options, {"log_view": ":/no/such/folder/log.txt"})
    assert message.startswith("-log_view :/no/such/folder/log.txt: the folder /no/such/folder"), message


@pytest.mark.slow
def test_sweep_members_get_the_command_line_and_their_own_options_only(tmp_path):
    """Each member runs under a prefix of its own: the sweep's command-line option reaches every
    member, a member's petsc.* key that member only, and a typo on the command line is refused
    as it was written."""
    import json

    import h5py
    scene = (REPO / "runs" / "paper" / "case2_up.toml").resolve()
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'scene = "{scene}"\nname = "opts"\n[set]\ntime.end = 2.0\ntime.output = 1.0\n'
                     f'[[variants]]\ntime.dt = 1.0\n[[variants]]\ntime.dt = 1.0\npetsc.ksp_type = "gmres"\n'
                     f'petsc.ksp_rtol = 1e-13\n')
    command = [sys.executable, "-m", "tts_petsc", "sweep", str(sweep), "-o", str(tmp_path / "out"), "--quiet"]
    proc = subprocess.run(command + ["-snes_rtol", "1e-9"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    members = sorted((tmp_path / "out" / "members").iterdir())
    seen = []
    for folder in members:
        with h5py.File(folder / "result.h5", "r") as f:
            seen.append(json.loads(f.attrs["petsc_options"]))
    assert [m["snes_rtol"] for m in seen] == ["1e-9", "1e-9"]
    assert [m["ksp_type"] for m in seen] == ["preonly", "gmres"] and "ksp_rtol" not in seen[0]
    proc = subprocess.run(command + ["--force", "-ksp_typo", "x"], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert "-ksp_typo x: no solver object read this option" in proc.stdout + proc.stderr, proc.stdout + proc.stderr
