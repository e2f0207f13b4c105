"""The converged reference of ``tts-petsc bench peers``: the swinging tether's end-mass track from an
independent integration of the lumped-mass ODE (classical RK4 at a quarter of a segment's wave
transit time, compiled with numba), sharing nothing with the program but numpy and numba.

The scene (issue "wave-resolving scenes"): a tether of unstretched length L = 1 km, rho A =
2.88e-3 kg/m, EA = 1.44e5 N, tension only (T = EA max(r - h, 0) / h, engineering strain, no
damping), fixed at the origin, a 10 kg end mass; released at rest, straight, unstretched and
horizontal along -x under uniform gravity g = 9.81 m/s^2 along -z.  N segments of h = L / N, node
masses rho A h (rho A h / 2 + 10 kg at the end); the top node is fixed.

Convergence: the lumped-mass error is nominally second order in h; the track at N = 800 is checked
against N = 400 and N = 200 and against a halved step (:func:`main`). Over 10-16 s the gaps shrink
~3x per halving (2.9e-3 m, 1.0e-3 m; a halved step: 5e-10 m): the N = 800 track is within ~1e-3 m
there. From the end mass's pass through the bottom of its swing (~17 s) on, the undamped tether
amplifies perturbations: over 10-30 s a halved step moves the N = 400 track by 0.05 m and the mesh
gaps do not shrink (0.05 m, 0.12 m); the reference is known to ~0.1 m there, not better (README
"bench peers"). ``python -m tts_petsc.bench.peers_reference`` recomputes the cached track
:data:`CACHE` (minutes); the file's header keeps the figures.
"""
from __future__ import annotations

from pathlib import Path

import numba
import numpy as np

LENGTH = 1000.0          # m
LINEAR_DENSITY = 2.88e-3  # kg/m
AXIAL_STIFFNESS = 1.44e5  # N
END_MASS = 10.0          # kg
G = 9.81                 # m/s^2
#: The error window of the benchmark, s, and its output interval.
WINDOW = (10.0, 30.0)
#: The part of the window before the end mass passes the bottom of its swing (~17 s), where the lumped-mass
#: track converges at second order; after it, perturbations (a step change of 1e-10 m) grow to
#: ~0.05 m by 30 s, and so do the gaps between meshes.
CONVERGED = (10.0, 16.0)
OUTPUT = 0.1
#: The cached reference's segment count and those it is checked against.
ELEMENTS = 800
CHECKS = (200, 400)
CACHE = Path(__file__).with_name("peers_reference.csv")


@numba.njit(cache=False)
def _accelerations(x, h, mass, k, out):
    """Node accelerations ``out`` (n, 3), m/s^2, of the free nodes at positions ``x`` (n, 3)."""
    n = x.shape[0]
    for i in range(n):
        out[i, 0] = 0.0
        out[i, 1] = 0.0
        out[i, 2] = -G * mass[i]
    for j in range(n):                  # segment j: node j - 1 (the origin for j = 0) -> node j
        d0, d1, d2 = x[j, 0], x[j, 1], x[j, 2]
        if j > 0:
            d0, d1, d2 = d0 - x[j - 1, 0], d1 - x[j - 1, 1], d2 - x[j - 1, 2]
        r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if r > h:
            f = k * (r - h) / r
            out[j, 0] -= f * d0
            out[j, 1] -= f * d1
            out[j, 2] -= f * d2
            if j > 0:
                out[j - 1, 0] += f * d0
                out[j - 1, 1] += f * d1
                out[j - 1, 2] += f * d2
    for i in range(n):
        out[i, 0] /= mass[i]
        out[i, 1] /= mass[i]
        out[i, 2] /= mass[i]


@numba.njit(cache=False)
def _rk4(x, v, h, mass, k, dt, steps):
    """``steps`` classical RK4 steps of dt (s) of x'' = a(x), in place."""
    n = x.shape[0]
    a1, a2, a3, a4 = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    xs = np.empty((n, 3))
    for _ in range(steps):
        _accelerations(x, h, mass, k, a1)
        xs[:] = x + 0.5 * dt * v
        _accelerations(xs, h, mass, k, a2)
        xs[:] = x + 0.5 * dt * v + 0.25 * dt * dt * a1
        _accelerations(xs, h, mass, k, a3)
        xs[:] = x + dt * v + 0.5 * dt * dt * a2
        _accelerations(xs, h, mass, k, a4)
        x += dt * v + dt * dt / 6.0 * (a1 + a2 + a3)
        v += dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


def end_mass_track(n: int, times, courant: float = 0.25) -> np.ndarray:
    """End-mass position (len(times), 3), m, of the N = ``n`` lumped-mass tether at ``times`` (s, on
    a grid of the step), by fixed-step RK4 at ``courant`` times the segment's wave transit h / c."""
    times = np.asarray(times, float)
    h = LENGTH / n
    mass = np.full(n, LINEAR_DENSITY * h)
    mass[-1] = LINEAR_DENSITY * h / 2 + END_MASS
    wave_speed = np.sqrt(AXIAL_STIFFNESS / LINEAR_DENSITY)
    grid = times[1] - times[0] if len(times) > 1 else times[0]
    per_output = max(1, int(np.ceil(grid / (courant * h / wave_speed))))
    dt = grid / per_output
    x = np.zeros((n, 3))
    x[:, 0] = -h * np.arange(1, n + 1)
    v = np.zeros((n, 3))
    track, now = np.empty((len(times), 3)), 0.0
    for i, t in enumerate(times):
        steps = int(round((t - now) / dt))
        _rk4(x, v, h, mass, AXIAL_STIFFNESS / h, (t - now) / steps if steps else 0.0, steps)
        now = t
        track[i] = x[-1]
    return track


def window_times(scale: float = 1.0) -> np.ndarray:
    """The output times of the error window, its span times ``scale`` (on the output grid), s."""
    first, last = (max(1, round(w * scale / OUTPUT)) for w in WINDOW)
    return OUTPUT * np.arange(first, last + 1)


def gaps(tracks: dict, times, window) -> list[float]:
    """max |x_a - x_b| over ``window`` (s) of each pair of successive tracks (keys in order), m."""
    keep = (times >= window[0] - 1e-9) & (times <= window[1] + 1e-9)
    keys = list(tracks)
    return [float(np.linalg.norm(tracks[b][keep] - tracks[a][keep], axis=1).max()) for a, b in zip(keys, keys[1:])]


def load_cache(path: Path = CACHE) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(times, end-mass track (nt, 3), the header lines: how it was made and its convergence)."""
    data = np.loadtxt(path, delimiter=",", comments="#")
    notes = [line[2:] for line in path.read_text().splitlines() if line.startswith("# ")]
    return data[:, 0], data[:, 1:4], notes[:-1]


def main() -> None:
    """Recompute :data:`CACHE` and write the convergence figures into its header: the gaps between
    N = 200, 400 and 800 (mesh) and between two steps at N = 400, over the whole window and over
    :data:`CONVERGED` (before the end mass passes the bottom of its swing, after which perturbations grow)."""
    times = window_times()
    tracks = {}
    for n in (*CHECKS, ELEMENTS):
        tracks[n] = end_mass_track(n, times)
        print(f"N = {n}: done", flush=True)
    steps = {0: tracks[CHECKS[1]], 1: end_mass_track(CHECKS[1], times, courant=0.125)}
    lines = [f"swinging tether end-mass track, lumped mass, N = {ELEMENTS}, RK4 at 0.25 h / c"]
    for window in (CONVERGED, WINDOW):
        mesh, step = gaps(tracks, times, window), gaps(steps, times, window)[0]
        lines.append(f"{window[0]:g}-{window[1]:g} s: max |x_400 - x_200| = {mesh[0]:.2e} m, max |x_800 - x_400| = "
                     f"{mesh[1]:.2e} m (ratio {mesh[0] / mesh[1]:.1f}; 4 = second order), N = 400 at half "
                     f"the step: {step:.2e} m")
    lines += ["generated by python -m tts_petsc.bench.peers_reference", "t s, x m, y m, z m"]
    np.savetxt(CACHE, np.column_stack([times, tracks[ELEMENTS]]), delimiter=",", fmt="%.10g",
               header="\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
