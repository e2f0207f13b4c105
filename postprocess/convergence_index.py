"""Convergence index R_{j,k} of the paper's Table 3 (Sec. III.B) from result.h5 files.

    python postprocess/convergence_index.py coarse.h5 finer.h5 [finest.h5 ...] [--times 100 2000 ...]

R_{j,k} = |X_c,k - X_c,j| / |X_c,j| x 100 %, X_c the climber's position in the orbital frame
(relative to the CM), for successive files j, k.  Reads the HDF5 files only.
"""
import argparse
import json
import sys

import numpy as np

from result_file import open_result

PAPER_TIMES = (100.0, 2000.0, 4000.0, 6000.0, 8000.0, 9500.0)


def climber_position(path, times):
    with open_result(path) as f:
        t = f["time"][:]
        X = f["climbers/position_orbital"][:, 0, :]
        name = json.loads(f.attrs["scene"])["name"]
    missing = [s for s in times if np.min(np.abs(t - s)) > 1e-6]
    if missing:
        sys.exit(f"convergence_index.py: error: {path} has no output at t = {missing[0]:g} s")
    return name, np.array([X[np.argmin(np.abs(t - s))] for s in times])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+")
    parser.add_argument("--times", nargs="+", type=float, default=PAPER_TIMES)
    args = parser.parse_args(argv)
    data = [climber_position(p, args.times) for p in args.results]
    header = "Time (s)" + "".join(f"  R[{a[0]},{b[0]}] (%)" for a, b in zip(data, data[1:]))
    print(header)
    for i, t in enumerate(args.times):
        row = [100 * np.linalg.norm(b[1][i] - a[1][i]) / np.linalg.norm(a[1][i]) for a, b in zip(data, data[1:])]
        print(f"{t:8.0f}" + "".join(f"  {r:{len(h)}.3f}" for r, h in zip(row, header.split("  ")[1:])))


if __name__ == "__main__":
    main()
