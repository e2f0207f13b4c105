r"""Paper Case 1 (Sec. III.A): the flexible NPFEM-ALE model against the two-piece rigid dumbbell.

Both scenes (``runs/paper/case1_up.toml``, ``case1_down.toml``: main satellite prescribed on its
circular orbit, 100 km tether in 2 elements, 1000 kg climber at 14.99 m/s for 5336 s, 1000 kg sub
satellite, BDF2) are run to the end through the public API (``load_scene`` + ``simulate``) and
checked from the ``result.h5`` they write. The reference is ``tests/reference/dumbbell.py``
(Lagrange's equations of two rigid pieces main -> climber -> sub with the tether's mass, exact
central gravity and the mass-flow term; it shares no code with the solver and is tested on its
own in ``test_dumbbell_reference.py``). Same data: l1(0) = 0.9 L (up) / 0.1 L (down),
dl1/dt = -14.99 / +14.99 m/s, m_c = m_s = 1000 kg, mu_l = rho A = 2.88e-3 kg/m, r0 = 6.6e6 m.

What may differ, and by how much
--------------------------------
With two elements and one climber node the flexible model has three nodes (main, climber, sub):
two straight lines, i.e. exactly the dumbbell's geometry, and the consistent mass matrix of a
linear element is exactly the rigid piece's uniformly distributed mass. The only physics the
dumbbell lacks is elasticity (EA = 1.44e5 N):

* stretch: the gravity-gradient load 3 omega^2 sum(m z) gives ~820 N above the climber and
  ~420 N below it (omega^2 = mu / r0^3), i.e. element strains 5.9e-3 and 2.9e-3 (measured:
  2.9e-3 .. 5.95e-3). The climber sits ~l1 eps1 = 530 m (up, t = 0) farther from the main
  satellite than the dumbbell's rigid piece of length l1 puts it, the strains (hence the moments of
  inertia and the gravity-gradient torques) change as the climber moves, and the climber's radial
  velocity is d(l1 (1 + eps1))/dt rather than dl1/dt, which changes the Coriolis forcing;
* axial (spring-mass) oscillations of climber and sub along the lines (periods ~50-160 s), which
  the rigid model cannot have. (Transverse waves/bending cannot appear with 2 straight elements.)

Measured (BDF2, output every 40 s, before writing this test, at commits 53d8ef8..fee8c18;
degrees, max over 0..5336 s, lines 1 / 2):

=========================  ===============  ===============
run                         up               down
=========================  ===============  ===============
dt = 1 s                    0.099 / 0.098    0.034 / 0.048
dt = 4 s (this test)        0.107 / 0.098    0.035 / 0.061
E x 10, dt = 2 s            0.012 / 0.010    0.004 / 0.008
E x 100, dt = 0.5 s         0.0011 / 0.0010  0.0004 / 0.0007
dumbbell with mu_l = 0      0.66 / 0.23      0.71 / 0.41
=========================  ===============  ===============

The difference falls in proportion to 1/E over two decades (0.1 -> 0.01 -> 0.001 deg): it is
the first-order elastic effect, and the flexible model converges to the dumbbell in the rigid
limit. Its size is what a strain of ~6e-3 can do: 0.1 deg is 1.4 % of the 7 deg amplitude, i.e. a
few eps1, accumulated as a slow drift (it peaks late, t ~ 5100 s in the up run, after ~1.8
libration periods, when the short upper piece and the strain of the lower one have changed most).
The time step adds <= 0.016 deg at dt = 4 s (dt = 8 s would add 0.05 deg, dt = 16 s 0.22 deg,
so 4 s is the largest step that keeps the comparison about physics; output every 40 s, which
samples the ~3000 s libration finely and keeps the HDF5/XDMF writing cheap).

Tolerance: |alpha_flex - alpha_dumbbell| <= 0.2 deg on both lines at every output time. That is
the measured elastic effect (0.11 deg worst) with a factor ~1.8 of margin for the dt = 4 s error
and for solver changes that keep the physics; it is 3 % of the 7 deg up-transfer amplitude.
It is fair (not loose) because the model errors we care about are larger: the same dumbbell
without the tether mass (mu_l = 0, a ~10 % amplitude error) differs from the flexible run by
0.65-0.71 deg on line 1, linearised gravity changes alpha by up to 0.9 deg, and a sign error in
the Coriolis/climber direction by ~10 deg; the tests below assert that the first and last of these
fail the tolerance. Wrong data in the flexible run are resolved too (measured, up): climber
900 kg instead of 1000 kg -> 1.6 deg, sub 900 kg -> 2.0 deg, half the tether density -> 0.44 deg.
A stiffer-tether run (E x 10) must come within 0.03 deg, which shows the
remaining difference is elasticity and not an error that happens to be small.

Climber trajectory (Fig. 4 / Fig. 6, X_o and Z_o): the raw difference is dominated by the stretch
along the line, |dr| <= l1 (eps1 + tol_alpha) (measured 527 m in Z_o, 90 m in X_o, allowed ~900 m
at the start of the up run, i.e. ~1 % of the 80 km transfer, invisible at the figures' scale).
Scaling the dumbbell's climber position by the flexible upper element's stretch
sqrt(1 + 2 eps1(t)) (Green strain, from result.h5) removes it, and what remains must be the
angle difference only: |dr| <= l1 tol_alpha.

Planar start: beta stays zero (|beta| < 1e-12 rad).

Runtime: ~15-20 s for the three flexible runs (up, down, stiff up) on one core.
"""
import json
from contextlib import contextmanager

import petsc4py

petsc4py.init([])      # before tts_petsc.driver imports PETSc (conftest.py does the same)

import h5py  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from petsc4py import PETSc  # noqa: E402
from tts_petsc.driver import simulate  # noqa: E402
from tts_petsc.scene import load_scene  # noqa: E402

from commands import REPO  # noqa: E402
from reference.dumbbell import simulate_dumbbell  # noqa: E402 (tests/reference: on sys.path by tests/conftest.py)

pytestmark = pytest.mark.slow

L = 1e5
T_END = 5336.0
DT, OUTPUT = 4.0, 40.0
TOL_ALPHA = np.radians(0.2)            # see module docstring
TOL_ALPHA_STIFF = np.radians(0.03)     # E x 10 (measured 0.012 deg at dt = 2 s)
EPS_MAX = 6.5e-3                       # bound on the static gravity-gradient strain (5.95e-3)
CASES = {"up": dict(l1_0=0.9 * L, speed_signed=-14.99), "down": dict(l1_0=0.1 * L, speed_signed=14.99)}
DUMBBELL = dict(L=L, m_climber=1000.0, m_sub=1000.0, mu_l=2.88e-3, r0=6.6e6)


@contextmanager
def clean_petsc_options():
    """Run with an empty PETSc options database and restore it afterwards.

    ``tts_petsc.solver.effective_options`` writes the defaults and the scene's ``[petsc]`` table
    into the process-wide database and never removes them, and it does not overwrite a key that
    is already there: an earlier Simulation in the same process (e.g. a test scene with the
    default ``ts_type = beuler``) would otherwise silently override these scenes' BDF2, and these
    runs would leak ``bdf`` into later tests. (Reported as a bug; the assertion on the recorded
    ``petsc_options`` below catches it if the isolation is ever removed.)
    """
    opts = PETSc.Options()
    saved = opts.getAll()
    for key in saved:
        opts.delValue(key)
    try:
        yield
    finally:
        for key in opts.getAll():
            opts.delValue(key)
        for key, value in saved.items():
            opts.setValue(key, value)


def run_flexible(case, out_dir, overrides=()):
    """Run runs/paper/case1_<case>.toml with overrides; return result.h5's datasets as arrays."""
    scene = load_scene(str(REPO / "runs" / "paper" / f"case1_{case}.toml"), list(overrides))
    out_dir.mkdir(parents=True, exist_ok=True)
    with clean_petsc_options():
        result = simulate(scene, output_dir=out_dir)
    with h5py.File(out_dir / "result.h5", "r") as f:
        options = json.loads(f.attrs["petsc_options"])
        assert options.get("ts_type") == "bdf" and options.get("ts_bdf_order") == "2", options
        data = {"status": f.attrs["status"], "result_status": result.status}
        for key in ("time", "libration/alpha", "libration/beta", "climbers/position_orbital",
                    "climbers/material_coordinate", "satellites/position_orbital",
                    "tether/element_offset", "tether/element_strain"):
            data[key] = f[key][()]
    off = data["tether/element_offset"]
    assert np.all(np.diff(off) == 2), "Case 1 must keep its two elements (main-climber, climber-sub)"
    data["eps1"] = data["tether/element_strain"][off[:-1]]      # element 0: main -> climber
    return data


def dumbbell(case, t, **changes):
    return simulate_dumbbell(t, **{**DUMBBELL, **CASES[case], **changes}, dt=DT)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for case in CASES:
        flex = run_flexible(case, tmp_path_factory.mktemp(f"case1_{case}"),
                            [f"time.dt={DT}", f"time.output={OUTPUT}"])
        out[case] = (flex, dumbbell(case, flex["time"]))
    return out


@pytest.mark.parametrize("case", CASES)
def test_case1_runs_to_the_end(runs, case):
    """Completed status in the file and the Result, outputs from 0 to 5336 s at the requested
    interval, and the climber at its prescribed material coordinate (the dumbbell's l1) all along."""
    flex, ref = runs[case]
    assert flex["status"] == "completed" and flex["result_status"] == "completed"
    t = flex["time"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(T_END)
    assert t.size == int(T_END // OUTPUT) + 2              # every 40 s plus the end time
    np.testing.assert_allclose(flex["climbers/material_coordinate"][:, 0], ref["l1"], atol=1e-6)
    expected_end = CASES[case]["l1_0"] + CASES[case]["speed_signed"] * T_END   # 13.4 m short of 0.1/0.9 L
    assert flex["climbers/material_coordinate"][-1, 0] == pytest.approx(expected_end, abs=1e-6)


@pytest.mark.parametrize("case", CASES)
def test_libration_angles_agree_with_the_dumbbell(runs, case):
    """alpha_1, alpha_2 within TOL_ALPHA = 0.2 deg of the dumbbell at every output; beta ~ 0;
    the angles are not trivially small (the comparison tests something)."""
    flex, ref = runs[case]
    alpha = flex["libration/alpha"]
    assert alpha.shape == ref["alpha"].shape == (flex["time"].size, 2)
    diff = np.abs(alpha - ref["alpha"]).max(axis=0)
    assert np.all(diff <= TOL_ALPHA), f"max |d alpha| = {np.degrees(diff)} deg"
    assert np.abs(flex["libration/beta"]).max() < 1e-12
    amplitude = np.degrees(np.abs(alpha).max(axis=0))
    assert amplitude[0] > (5.0 if case == "up" else 4.0), amplitude    # 7.1 / 5.4 deg
    assert amplitude[1] > 2.0, amplitude                               # 3.2 / 3.6 deg


@pytest.mark.parametrize("case", CASES)
def test_tolerance_resolves_wrong_models(runs, case):
    """The 0.2 deg tolerance would catch a dumbbell (or solver) that drops the tether's 288 kg
    (differs by > 2 x the tolerance) or gets the sense of the Coriolis forcing wrong (> 10 x)."""
    flex, ref = runs[case]
    alpha = flex["libration/alpha"]
    massless = dumbbell(case, flex["time"], mu_l=0.0)
    assert np.abs(alpha - massless["alpha"]).max(axis=0)[0] > 2 * TOL_ALPHA
    assert np.abs(alpha + ref["alpha"]).max(axis=0).min() > 10 * TOL_ALPHA   # mirrored response


@pytest.mark.parametrize("case", CASES)
def test_climber_trajectory_agrees_with_the_dumbbell(runs, case):
    """Climber in the orbital frame (X_o, Z_o; Y_o = 0): within the stretch plus the angle
    tolerance of the rigid piece, and within the angle tolerance alone once the dumbbell's piece
    is stretched by the flexible upper element's sqrt(1 + 2 eps1)."""
    flex, ref = runs[case]
    r = flex["climbers/position_orbital"][:, 0, :]
    rd = ref["climber_orbital"]
    l1 = ref["l1"]
    # the CM (= origin) is the prescribed main satellite
    np.testing.assert_allclose(flex["satellites/position_orbital"][:, 0, :], 0.0, atol=1e-6)
    assert np.abs(r[:, 1]).max() < 1e-6
    eps1 = flex["eps1"]
    assert 0.0 < eps1.min() and eps1.max() < EPS_MAX
    raw = np.abs(r - rd)[:, [0, 2]]
    assert np.all(raw <= (l1 * (EPS_MAX + TOL_ALPHA))[:, None]), raw.max(axis=0)
    stretched = rd * np.sqrt(1.0 + 2.0 * eps1)[:, None]
    assert np.all(np.linalg.norm(r - stretched, axis=1) <= l1 * TOL_ALPHA)
    # ... and the stretch is what the raw difference is made of: removing it must help
    assert np.abs(r - stretched).max() < 0.5 * np.abs(r - rd).max()
    # the trajectory spans the transfer (Fig. 4 / Fig. 6: ~80 km in Z_o, km-scale swing in X_o)
    assert np.ptp(r[:, 2]) > 7.9e4 and np.abs(r[:, 0]).max() > 500.0


def test_difference_shrinks_with_a_stiffer_tether(runs, tmp_path):
    """Up transfer with E x 10 (strain 6e-4): within 0.03 deg of the dumbbell and at most 1/4 of
    the nominal difference, so the nominal 0.1 deg is the elastic effect (rigid limit E -> inf)."""
    flex = run_flexible("up", tmp_path, ["tether.youngs_modulus=7.2e11", "time.dt=2", f"time.output={OUTPUT}"])
    assert flex["status"] == "completed"
    ref = dumbbell("up", flex["time"])
    stiff = np.abs(flex["libration/alpha"] - ref["alpha"]).max(axis=0)
    nominal_flex, nominal_ref = runs["up"]
    nominal = np.abs(nominal_flex["libration/alpha"] - nominal_ref["alpha"]).max(axis=0)
    assert np.all(stiff <= TOL_ALPHA_STIFF), np.degrees(stiff)
    assert np.all(stiff <= 0.25 * nominal), (np.degrees(stiff), np.degrees(nominal))
