"""``tts-petsc bench tradeoff``: libration (and position) error against wall time over (a) the
time step, fixed and error-controlled (``time.tolerance``), (b) the integrator, (c) the element
count (a tether without climbers: a fixed mesh cannot let a climber cross a normal node)."""
from __future__ import annotations

import time as wallclock

from ..scene import load_scene
from .runs import (CASE2_SCENE, INTEGRATORS, Run, alpha_error, position_error, run_scene, time_scale,
                   with_time_grid)
from .tables import adapt_header, adapt_row, machine_lines, print_rank0, table_header, table_row

#: Tolerances of the error-controlled rows of ``bench tradeoff`` (m) and their largest step (s).
TRADEOFF_TOLERANCES = (0.3, 0.1, 0.03, 0.01)
ADAPT_DT_MAX = 5.0


def tradeoff(scale: float | None = None, dts=(0.5, 1.0, 2.0, 5.0, 10.0), integrators=tuple(INTEGRATORS),
             dt_ref=0.125, elements=(2, 4, 8, 16), elements_ref=32, dt_elements=0.25,
             dt_element_error=(0.5, 1.0), end=3000.0, output=10.0, scene_path=CASE2_SCENE,
             tolerances=TRADEOFF_TOLERANCES, dt_max=ADAPT_DT_MAX):
    """Speed against accuracy over the time step (fixed, and error-controlled at ``tolerances``),
    the integrator and the element count."""
    scale = time_scale() if scale is None else scale
    started = wallclock.perf_counter()
    end = end * scale
    base = load_scene(str(scene_path)).to_dict()
    print_rank0("tts-petsc bench tradeoff")
    for line in machine_lines():
        print_rank0(line)
    print_rank0(f"error: max over output times (every {output:g} s) of |alpha - alpha_ref| over all lines, "
                f"degrees; energy: max over output times of |E - E0 - W|, J")
    runs = {}
    ref = _time_step_study(runs, base, end, output, dts, dt_ref, tolerances, dt_max)
    _integrator_study(runs, base, end, output, dts, integrators, ref)
    _element_study(base, end, output, elements, elements_ref, dt_elements, dt_element_error)
    print_rank0("")
    print_rank0(f"bench tradeoff: {wallclock.perf_counter() - started:.1f} s in all")
    return runs


def _time_step_study(runs: dict, base: dict, end: float, output: float, dts, dt_ref: float,
                     tolerances, dt_max: float) -> Run:
    """(a) Case 2 with its climber, BDF2 at each of ``dts`` and error-controlled at each of
    ``tolerances``, against the reference run at ``dt_ref`` (returned); the runs go into ``runs``
    keyed (integrator, dt) and ("tolerance", tolerance)."""
    climb = with_time_grid(base, end, dt_ref, output)
    print_rank0("")
    print_rank0(f"(a) time step and (b) integrator: Case 2 (2 elements, climber going up at 1 m/s from "
                f"p = 9900 m), t = 0 .. {end:g} s; reference BDF2 dt = {dt_ref:g} s")
    print_rank0(table_header())
    ref = run_scene(climb, INTEGRATORS["bdf2"], {"study": "ref", "integrator": "bdf2", "dt": dt_ref,
                                                 "elements": base["tether"]["elements"]})
    print_rank0(table_row(ref, 0.0, note="(reference)"))
    if ref.error:
        print_rank0("reference failed: studies (a) and (b) have no error measure")
    print_rank0("")
    print_rank0("(a) time step, BDF2")
    print_rank0(table_header())
    for dt in dts:
        r = run_scene(with_time_grid(base, end, dt, output), INTEGRATORS["bdf2"],
                      {"study": "a:dt", "integrator": "bdf2", "dt": dt, "elements": base["tether"]["elements"]})
        runs[("bdf2", dt)] = r
        print_rank0(table_row(r, alpha_error(r, ref).max(), position_m=position_error(r, ref)))
    print_rank0("")
    print_rank0(f"(a) error-controlled steps, BDF2 (time.tolerance: the position error allowed by the end "
                f"of the run, against max|dX| over the satellites and the climber; first step time.dt = 1 s, "
                f"at most time.dt_max)")
    print_rank0(adapt_header())
    for tolerance in tolerances:
        r = run_scene(with_time_grid(base, end, 1.0, output, tolerance, dt_max), INTEGRATORS["bdf2"],
                      {"study": "a:tol", "integrator": "bdf2", "tolerance": tolerance, "dt_max": dt_max,
                       "elements": base["tether"]["elements"]})
        runs[("tolerance", tolerance)] = r
        print_rank0(adapt_row(r, ref))
    return ref


def _integrator_study(runs: dict, base: dict, end: float, output: float, dts, integrators, ref: Run):
    """(b) each of ``integrators`` at each of ``dts`` against ``ref``; the BDF2 rows are those of
    (a), taken from ``runs``, the new runs go into it."""
    print_rank0("")
    print_rank0("(b) integrator (bdf2 rows repeated from (a))")
    print_rank0(table_header())
    for name in integrators:
        for dt in dts:
            r = runs.get((name, dt))
            if r is None:
                r = run_scene(with_time_grid(base, end, dt, output), INTEGRATORS[name],
                              {"study": "b:integr", "integrator": name, "dt": dt,
                               "elements": base["tether"]["elements"]})
                runs[(name, dt)] = r
            else:
                r = Run(**{**r.__dict__, "label": dict(r.label, study="b:integr")})
            print_rank0(table_row(r, alpha_error(r, ref).max(), position_m=position_error(r, ref)))


def _element_study(base: dict, end: float, output: float, elements, elements_ref: int,
                   dt_elements: float, dt_element_error):
    """(c) the Case 2 tether without its climber, pitched 5 deg, at each element count of
    ``elements`` against ``elements_ref`` elements (BDF2, dt = ``dt_elements`` s), and the
    time-step error of that study from runs at ``dt_element_error`` (Richardson)."""
    free = dict(base, name="case2_libration", climbers=[],
                initial=dict(base["initial"], pitch_deg=5.0))
    print_rank0("")
    print_rank0(f"(c) element count: Case 2 tether with no climber, initial pitch 5 deg, t = 0 .. {end:g} s, "
                f"BDF2 dt = {dt_elements:g} s; reference {elements_ref} elements at the same dt")
    print_rank0(table_header())

    def free_run(n, dt, study):
        return run_scene(with_time_grid(dict(free, tether=dict(free["tether"], elements=n)), end, dt, output),
                         INTEGRATORS["bdf2"], {"study": study, "integrator": "bdf2", "dt": dt, "elements": n})

    eref = free_run(elements_ref, dt_elements, "ref")
    print_rank0(table_row(eref, 0.0, note="(reference)"))
    for n in elements:
        r = free_run(n, dt_elements, "c:elems")
        print_rank0(table_row(r, alpha_error(r, eref).max(), position_m=position_error(r, eref)))
    print_rank0("")
    print_rank0(f"(c) time-step error of the element study: {elements_ref} elements at larger dt against "
                f"dt = {dt_elements:g} s")
    print_rank0(table_header())
    dt_err = {}
    for dt in dt_element_error:
        r = free_run(elements_ref, dt, "c:dt")
        dt_err[dt] = alpha_error(r, eref).max()
        print_rank0(table_row(r, dt_err[dt], position_m=position_error(r, eref)))
    if dt_err:
        dt0 = min(dt_err)
        ratio = dt0 / dt_elements
        print_rank0(f"estimated time-step error of the dt = {dt_elements:g} s runs (BDF2, second order, "
                    f"Richardson from dt = {dt0:g} s): {dt_err[dt0] / (ratio ** 2 - 1):.3e} deg")
