"""Gravity model "j2" (central + J2, tts_petsc/physics/gravity.py): the compiled point function's
gradient and Hessian against finite differences and against the oracle's independent J2 field
(tests/oracle/gravity.py, a quadratic form over r^5), and the orbit the program's own stepping
gives a "single point mass" (a 10 m, 29 g tether between 100 kg and 1 kg: the tether's own
dynamics do not move its centre of mass measurably):

* the nodal regression of an inclined circular orbit against the first-order secular rate
  dOmega/dt = -3/2 n J2 (R_E/a)^2 cos i, with a the time-mean radius of the centre of mass over
  whole orbits and n = sqrt(mu / a^3).  The formula's own error is O(J2) relative, and
  depends on the inclination: measured with an independent integrator (scipy DOP853, rtol 1e-12,
  5 orbits from the same start), -9.5e-4 at 20 deg, +1.3e-3 at 60 deg and +2.1e-3 at 85 deg at
  a = 7000 km, but below 1e-4 near 37.8 deg (sin^2 i = 3/8), where its second-order (J2^2)
  correction changes sign, and +3.9e-4 at 60 deg at a = 2 R_E.  The tests sit where the formula
  is good to a few 1e-4, so that 1e-3 tests the program, not the formula;
* the equatorial mean motion n^2 = mu / a^3 (1 + 3/2 J2 (R_E/a)^2): the frame's rate of the
  equilibrium start and the centre of mass's inertial rate over an orbit;
* the energy balance (the J2 potential energy is in energy/gravity) on an inclined orbit;
* equilibrium starts (at rest in the equator, forced by mrad inclined), and a restart and a
  remesh on an inclined orbit, where the pole turns in the rotating axes.
"""
import numpy as np
import pytest

from oracle.gravity import field_for as oracle_field_for
from scenes import make_scene
from tts_petsc import simulate
from tts_petsc.physics.gravity import EARTH_J2, EARTH_RADIUS, field_for
from tts_petsc.scene import scene_from_dict

MU = 3.986004418e14


def inclined(inclination=51.6, radius=7.0e6):
    return make_scene(gravity={"model": "j2"}, orbit={"radius": radius, "inclination_deg": inclination})


def points(n=64, seed=3):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 3)) * 3e6
    X[:, 0] += 7e6
    return X


@pytest.mark.parametrize("inclination", [0.0, 51.6, 97.8])
def test_gradient_and_hessian_are_the_potentials_derivatives(inclination):
    field = field_for(inclined(inclination).gravity, inclined(inclination).orbit)
    X = points()
    h = 2.0                                         # m: central differences, error ~ h^2 phi''' / 6
    eye = np.eye(3)
    grad = np.stack([(field.potential(X + h * e) - field.potential(X - h * e)) / (2 * h) for e in eye], -1)
    hess = np.stack([(field.gradient(X + h * e) - field.gradient(X - h * e)) / (2 * h) for e in eye], -1)
    g, H = field.gradient(X), field.hessian(X)
    assert np.abs(grad - g).max() < 1e-8 * np.abs(g).max()
    assert np.abs(hess - H).max() < 1e-8 * np.abs(H).max()
    np.testing.assert_array_equal(H, np.swapaxes(H, -1, -2))
    # The J2 part is resolved: it differs from central gravity by ~1e-3 of it.
    central = field_for(make_scene(orbit={"radius": 7.0e6}).gravity, make_scene(orbit={"radius": 7.0e6}).orbit)
    assert np.abs(g - central.gradient(X)).max() > 1e-4 * np.abs(g).max()


@pytest.mark.parametrize("inclination", [0.0, 51.6, 142.0])
def test_compiled_field_equals_the_oracle(inclination):
    scene = inclined(inclination)
    compiled, oracle = field_for(scene.gravity, scene.orbit), oracle_field_for(scene.gravity, scene.orbit)
    X = points()
    for what in ("potential", "gradient", "hessian"):
        a, b = getattr(compiled, what)(X), getattr(oracle, what)(X)
        assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max(), what


def test_equator_values_and_defaults():
    """The defaults are the Earth's; on the equator the force is radial, of the J2 formula's size,
    and the potential is zero on the orbit radius."""
    scene = inclined(30.0)
    assert (scene.gravity.j2, scene.gravity.earth_radius) == (EARTH_J2, EARTH_RADIUS) == (1.08262668e-3, 6378137.0)
    field = field_for(scene.gravity, scene.orbit)
    R = scene.orbit.radius
    g = field.gradient(np.array([R, 0.0, 0.0]))
    assert g[0] == pytest.approx(MU / R ** 2 * (1 + 1.5 * EARTH_J2 * (EARTH_RADIUS / R) ** 2), rel=1e-14)
    assert abs(g[1]) + abs(g[2]) < 1e-15 * g[0]
    i = np.radians(30.0)
    for X in ([R, 0.0, 0.0], [0.0, R * np.cos(i), -R * np.sin(i)]):      # the equator: normal to (0, sin i, cos i)
        assert abs(field.potential(np.array(X))) < 1e-8 * MU / R
    assert field.potential(np.array([0.0, R * np.sin(i), R * np.cos(i)])) > 1e-4 * MU / R    # over the pole


def point_mass(radius, inclination, orbits, dt):
    """The centre of mass's times, position and velocity (inertial, the program's axes) of the
    single point mass over ``orbits`` orbits, and the run's result."""
    period = 2 * np.pi * np.sqrt(radius ** 3 / MU)
    scene = scene_from_dict({
        "name": "j2_point_mass", "orbit": {"radius": radius, "inclination_deg": inclination},
        "gravity": {"model": "j2"}, "main": {"mass": 100.0}, "sub": {"mass": 1.0},
        "tether": {"length": 10.0, "elements": 1, "youngs_modulus": 1e8},
        "time": {"end": round(orbits * period / (5 * dt)) * 5 * dt, "dt": dt, "output": 5 * dt},
        "petsc": {"ts_type": "bdf", "ts_bdf_order": 2}})
    weights = np.array([100.0, 1.0]) + scene.tether.mass / 2       # exact for the element's linear fields
    found = []

    def record(view, rows):
        if rows is not None:
            found.append((view.time, weights @ rows["tether/position_inertial"] / weights.sum(),
                          weights @ rows["tether/velocity_inertial"] / weights.sum()))
    result = simulate(scene, hooks=[record])
    assert result.ok
    t, X, V = (np.array(column) for column in zip(*found))
    return t, X, V, result


def secular_rate(t, angle, rate):
    """The slope of ``angle`` (rad) over t (s), fitted with the orbit's first and second
    harmonics (orbital rate ``rate``) that carry its short-period terms."""
    A = np.column_stack([np.ones_like(t), t] + [f(k * rate * t) for k in (1, 2) for f in (np.sin, np.cos)])
    return np.linalg.lstsq(A, angle, rcond=None)[0][1]


@pytest.mark.parametrize("radius, inclination, dt", [
    (7.0e6, 37.76, 5.0),
    pytest.param(7.0e6, 142.24, 5.0, marks=pytest.mark.slow),               # retrograde: the node advances
    pytest.param(2 * EARTH_RADIUS, 60.0, 10.0, marks=pytest.mark.slow),
])
def test_nodal_regression_of_an_inclined_circular_orbit(radius, inclination, dt):
    t, X, V, _ = point_mass(radius, inclination, 3, dt)
    i = np.radians(inclination)
    # The program's axes (x the ascending node, z the initial orbit normal) in equatorial ones.
    to_equatorial = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(i), -np.sin(i)], [0.0, np.sin(i), np.cos(i)]])
    h = np.cross(X, V) @ to_equatorial.T
    node = np.unwrap(np.arctan2(h[:, 0], -h[:, 1]))                   # right ascension of the node
    a = np.linalg.norm(X, axis=1).mean()
    n = np.sqrt(MU / a ** 3)
    expected = -1.5 * n * EARTH_J2 * (EARTH_RADIUS / a) ** 2 * np.cos(i)
    rate = secular_rate(t, node, n)
    assert rate == pytest.approx(expected, rel=1e-3)
    assert abs(node[-1] - node[0]) > 1e-3                               # it moved (0.004 to 0.02 rad)


def test_equatorial_mean_motion():
    """The equilibrium start's frame rate is the J2 formula's, and the point mass keeps it: its
    inertial angle grows at that rate and its radius stays put (a relative equilibrium of the
    frame; Kepler's rate differs by 7e-4)."""
    R = 7.0e6
    t, X, V, result = point_mass(R, 0.0, 1, 10.0)
    n = np.sqrt(MU / R ** 3 * (1 + 1.5 * EARTH_J2 * (EARTH_RADIUS / R) ** 2))
    angle = np.unwrap(np.arctan2(X[:, 1], X[:, 0]))
    slope = np.polyfit(t, angle, 1)[0]
    assert slope == pytest.approx(n, rel=1e-8)
    assert abs(slope / np.sqrt(MU / R ** 3) - 1) > 5e-4
    radius = np.linalg.norm(X, axis=1)
    assert np.abs(radius - radius[0]).max() < 1e-3                     # m
    assert np.abs(X[:, 2]).max() < 1e-6


@pytest.mark.parametrize("inclination, bound", [(0.0, 1e-9), (51.6, 1e-2)])
def test_an_equilibrium_start_stays_near_it(inclination, bound):
    """The 10 km Case 2 tether started at the static equilibrium over an orbit: in the equator a
    relative equilibrium of the frame (no libration, as under central gravity); inclined, the pole
    turns in the frame and forces a libration of a few mrad (measured 4.8 and 3.2 mrad) and a
    tension change of ~1 %, the O(J2) of the gravity gradient."""
    scene = make_scene(gravity={"model": "j2"}, orbit={"inclination_deg": inclination}, climbers=[],
                       time={"end": 5400.0, "dt": 10.0, "output": 50.0}, petsc={"ts_type": "bdf", "ts_bdf_order": 2})
    result = simulate(scene)
    assert result.ok
    assert np.abs(result.alpha).max() < bound and np.abs(result.beta).max() < bound          # rad
    if inclination:
        assert np.abs(result.alpha).max() > 1e-2 * bound                                    # forced
    low, high = result.figures["tension_min"], result.figures["tension_max"]
    assert high - low < 0.02 * high


@pytest.mark.slow
def test_energy_balance_on_an_inclined_j2_orbit():
    """total - total(0) = drive work with a climber driven along the tether: its residual is the
    integrator's (BDF2: a quarter at half the step; measured 81 J at dt = 1 s, as central gravity's
    15 J in the same scene), a few 1e-6 of the ~2.5e7 J that the inclined orbit exchanges
    between kinetic and J2 potential energy as its latitude changes (the balance would miss that
    if energy/gravity left the J2 term out)."""
    climber = {"mass": 100.0, "start": 9900.0, "direction": "up", "speed": 10.0, "distance": 2000.0,
               "profile": "start-stop", "tau": 0.5}
    residuals = []
    for dt in (1.0, 0.5):
        scene = make_scene(gravity={"model": "j2"}, orbit={"inclination_deg": 51.6}, climbers=[climber],
                           time={"end": 400.0, "dt": dt, "output": 4.0}, petsc={"ts_type": "bdf", "ts_bdf_order": 2})
        r = simulate(scene, keep_rows=True)
        assert r.ok
        residuals.append(np.abs(r.energy_total - r.energy_total[0] - r.drive_work).max())
    assert r.drive_work[-1] > 3e3                                    # J: the climber was driven up
    field = field_for(scene.gravity, scene.orbit)
    central = field_for(make_scene().gravity, make_scene().orbit)
    X = np.array([row["cm/position_inertial"] for row in r.rows])
    j2_part = (field.potential(X) - central.potential(X)) * 2128.8               # J, the system's mass
    assert np.ptp(j2_part) > 1e7
    assert np.ptp(r.series["energy/gravity"]) > 1e7
    assert residuals[1] < 0.3 * residuals[0], residuals
    assert residuals[1] < 2e-6 * np.ptp(j2_part), residuals


@pytest.mark.slow
def test_restart_and_remesh_on_an_inclined_j2_orbit(tmp_path):
    """Backward Euler, a remeshed climber run (a merge at 435 s) on an inclined J2 orbit, stopped
    at 300 s and continued from its checkpoint: it ends where the uninterrupted run ends (the
    field's pole is set in the rotating axes from t, also after a restart and a remesh)."""
    from commands import REPO
    from events import StopAt
    from tts_petsc import load_scene
    from tts_petsc.driver import Simulation, restart
    from tts_petsc.io.results import open_result
    overrides = ["time.end=600", "time.output=10", "gravity.model=j2", "orbit.inclination_deg=51.6",
                 "petsc.ts_type=beuler", "petsc.ts_bdf_order=false"]
    scene = load_scene(REPO / "runs" / "paper" / "discretization_10.toml", overrides)
    Simulation(scene).run(tmp_path / "ref", progress=False)
    with pytest.raises(KeyboardInterrupt):
        Simulation(scene).run(tmp_path / "cut", progress=False, hooks=[StopAt(300.0)])
    result = restart(tmp_path / "cut").run(tmp_path / "cut", progress=False, resume=True)
    assert result.status == "completed"
    with open_result(tmp_path / "ref" / "result.h5") as ref, open_result(tmp_path / "cut" / "result.h5") as got:
        assert len(ref["remesh/kind"][()]) >= 1
        np.testing.assert_array_equal(got["time"][()], ref["time"][()])
        for key in ("libration/alpha", "libration/beta", "cm/position_inertial"):
            a, b = got[key][()], ref[key][()]
            assert np.abs(a - b).max() <= 1e-9 * np.abs(b).max(), key
        assert np.abs(ref["libration/beta"][()]).max() > 1e-5          # the inclined field's out-of-plane forcing
