"""Writes tether outputs with TetherXdmfWriter until it is killed (tests/test_xdmf_crash.py).

Usage: python tests/xdmf_crash_writer.py DIR SEED [--die-at K {open,rows,time}]

Output k has a node count drawn from ``SEED`` and ``k`` (as a remeshed run's changes) and values
computed from k and the node index, so that a test can recompute every value of every output
(:func:`step`). The line ``ready`` is printed once the writer is constructed. With ``--die-at``
the process kills itself with SIGKILL during the write of output K: as soon as tether.h5 is
open for writing (``open``), after the rows are flushed (``rows``) or after ``/time`` is
(``time``), before the indexes are updated.
"""
import os
import signal
import sys

import numpy as np

N_MAX = 2000
ATTRIBUTES = {"version": "crash-test", "git_revision": "0" * 40}


def node_count(seed, k):
    return int(np.random.default_rng([seed, k]).integers(2, N_MAX + 1))


def step(seed, k):
    """(time, points, point_data, cell_data) of output k."""
    n = node_count(seed, k)
    i = np.arange(n, dtype=float)
    points = k + np.column_stack([i, i + 0.25, i + 0.5])
    point_data = {"material_coordinate": k + i + 0.125, "velocity": -(k + points),
                  "node_kind": ((k + np.arange(n)) % 4).astype(np.int32)}
    j = i[:-1]
    cell_data = {"tension": k + j + 0.5, "strain": 1e-3 * (k + j)}
    return 0.5 * k, points, point_data, cell_data


def die_during(writer, k, stage):
    """SIGKILL this process inside the write of output ``k``, at ``stage`` (module doc)."""
    import h5py
    if stage == "open":
        open_file = h5py.h5f.open

        def open_then_die(name, flags=h5py.h5f.ACC_RDWR, **kwargs):
            fid = open_file(name, flags, **kwargs)
            if writer.n_steps == k and flags & h5py.h5f.ACC_RDWR:
                os.kill(os.getpid(), signal.SIGKILL)
            return fid
        h5py.h5f.open = open_then_die
        return
    flush = h5py.File.flush
    committed = {"rows": k, "time": k + 1}[stage]

    def flush_then_die(self):
        flush(self)
        if writer.n_steps == k and self["time"].shape[0] == committed:
            os.kill(os.getpid(), signal.SIGKILL)
    h5py.File.flush = flush_then_die


def main(directory, seed, *die_at):
    from tts_petsc.io.xdmf import TetherXdmfWriter
    seed = int(seed)
    writer = TetherXdmfWriter(directory, attributes=ATTRIBUTES)
    if die_at:
        die_during(writer, int(die_at[1]), die_at[2])
    print("ready", flush=True)
    for k in range(10**6):
        writer.write(*step(seed, k))


if __name__ == "__main__":
    main(*sys.argv[1:])
