"""A reader that has an output file open does not make the run fail (tts_petsc/io/swmr.py).

HDF5 gives a process that opens a file to read a shared lock; an open for writing meets it as
"unable to lock file".  The writer waits for the reader to close the file (up to LOCK_WAIT), and
says why when it does not."""
import subprocess
import sys
import threading

import h5py
import numpy as np
import pytest

from tts_petsc.io import swmr

HOLDER = """
import sys, h5py
f = h5py.File(sys.argv[1], "r", swmr=sys.argv[2] == "swmr")
print("held", flush=True)
sys.stdin.readline()          # hold the file until told to close it
f.close()
print("closed", flush=True)
"""


@pytest.fixture
def h5file(tmp_path):
    path = tmp_path / "f.h5"
    with h5py.File(path, "w", libver="latest") as f:
        f.create_dataset("x", data=np.zeros(3), maxshape=(None,))
    return path


def hold(path, mode):
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(path), mode], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline() == "held\n"
    return proc


@pytest.mark.parametrize("mode", ["plain", "swmr"])
def test_the_writer_waits_for_a_reader_to_close_the_file(h5file, mode, monkeypatch):
    reader = hold(h5file, mode)
    opened, refused = {}, threading.Event()
    pause = swmr._wait_for_reader

    def noted_pause():
        refused.set()                        # the writer met the reader's lock at least once
        pause()
    monkeypatch.setattr(swmr, "_wait_for_reader", noted_pause)

    def open_for_writing():
        try:
            opened["file"] = swmr.open_swmr_writer(h5file)
        except OSError as error:            # noqa: PERF203
            opened["error"] = error
    writer = threading.Thread(target=open_for_writing)
    writer.start()
    assert refused.wait(timeout=2 * swmr.LOCK_WAIT)
    reader.stdin.write("close\n")
    reader.stdin.flush()
    assert reader.stdout.readline() == "closed\n"
    reader.wait(timeout=60)
    writer.join(timeout=2 * swmr.LOCK_WAIT)
    assert "error" not in opened, opened.get("error")
    with opened["file"] as f:
        f["x"].resize(4, axis=0)
        f["x"][3] = 1.0
    with h5py.File(h5file, "r") as f:
        np.testing.assert_array_equal(f["x"][()], [0, 0, 0, 1])


def test_a_reader_that_keeps_the_file_open_is_named(h5file, monkeypatch):
    monkeypatch.setattr(swmr, "LOCK_WAIT", 0.2)
    reader = hold(h5file, "plain")
    try:
        with pytest.raises(swmr.FileBusyError, match="another process has the file open"):
            swmr.open_swmr_writer(h5file)
    finally:
        reader.stdin.write("close\n")
        reader.stdin.flush()
        reader.wait(timeout=60)
