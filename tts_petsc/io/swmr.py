"""HDF5 files opened for writing in single-writer/multiple-reader (SWMR) mode, at once.

``h5py.File(path, "r+")`` followed by ``swmr_mode = True`` leaves a moment in which the file is
marked as open by an ordinary writer: killed then, it opens neither plainly nor as an SWMR
reader ("file is not already open for SWMR writing").  Opened with ``H5F_ACC_SWMR_WRITE`` there
is no such moment.  Once open, an SWMR writer holds no file lock, so readers come and go; but
the open itself meets the shared lock of any process that has the file open to read (``h5ls``,
HDFView, ParaView reading a time step, a plot script, a test polling the file) as "unable to
lock file": it waits up to :data:`LOCK_WAIT` for that reader to close the file.
"""
from __future__ import annotations

import os
import time as wallclock

import h5py

#: How long an open for writing waits for readers that hold the file (s).
LOCK_WAIT = 30.0


class FileBusyError(OSError):
    """A reader kept the file open for longer than :data:`LOCK_WAIT`."""


def open_swmr_writer(path) -> h5py.File:
    """``path`` (str or Path) opened for reading and writing directly in SWMR mode (module doc)."""
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_LATEST, h5py.h5f.LIBVER_LATEST)
    flags = h5py.h5f.ACC_RDWR | h5py.h5f.ACC_SWMR_WRITE
    deadline = wallclock.monotonic() + LOCK_WAIT
    while True:
        try:
            return h5py.File(h5py.h5f.open(os.fsencode(path), flags, fapl=fapl))
        except OSError as error:
            if "unable to lock file" not in str(error):
                raise
            if wallclock.monotonic() > deadline:
                raise FileBusyError(f"{os.fsdecode(path)}: another process has the file open (a reader "
                                    f"such as h5ls, HDFView, ParaView or a plot script holds HDF5's lock) "
                                    f"and did not close it in {LOCK_WAIT:g} s: close it and try again") from None
        _wait_for_reader()


def _wait_for_reader():
    """The pause between two tries of an open that met a reader's lock."""
    wallclock.sleep(0.05)
