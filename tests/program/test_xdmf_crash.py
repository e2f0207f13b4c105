"""tether.h5 and its indexes after the writer is killed (SIGKILL), recovered and resumed.

``tests/xdmf_crash_writer.py`` writes outputs whose node counts vary (as in a remeshed run) and
whose values the tests recompute (:func:`xdmf_crash_writer.step`). After every kill the files
must be readable (h5py in SWMR mode; after :func:`recover`, a plain h5py open and ParaView), each
index must parse and reference only committed rows, and every value it references must be the
one written.
"""
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

import xdmf_crash_writer as crash
from commands import HELPERS, program_env
from test_paraview import INDEX, READERS, differences, paraview_test, run_probe
from tts_petsc.io.xdmf import TetherXdmfWriter, recover
from xdmf_index import INDEX_NAMES, elements, grids, resolve

WRITER = HELPERS / "xdmf_crash_writer.py"
KILL_DELAYS_S = np.random.default_rng(20240611).uniform(0.0, 1.5, 6)
TIMEOUT_S = 30


def start_writer(directory, seed, *die_at):
    proc = subprocess.Popen([sys.executable, str(WRITER), str(directory), str(seed), *die_at],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=program_env())
    try:
        assert proc.stdout.readline() == "ready\n", proc.communicate(timeout=TIMEOUT_S)[1]
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    return proc


def wait_killed(proc, timeout_s=TIMEOUT_S):
    """Wait for the writer to die of SIGKILL (killing it if it outlives ``timeout_s``)."""
    try:
        _, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"the writer was still running after {timeout_s} s")
    assert proc.returncode == -signal.SIGKILL, stderr


def expected(seed, k):
    """{key in the index: values} of output k, as the crash writer wrote them."""
    _, points, point_data, cell_data = crash.step(seed, k)
    n = len(points)
    return {"Topology": np.column_stack([np.arange(n - 1), np.arange(1, n)]),
            "Geometry": points, **point_data, **cell_data}


def loaded(h5):
    """Every dataset of an open tether.h5, in memory, by absolute path."""
    arrays = {}
    h5.visititems(lambda name, obj: arrays.update({"/" + name: obj[()]})
                  if isinstance(obj, h5py.Dataset) else None)
    return arrays


def is_nodal(dataset):
    return dataset == "/geometry" or dataset.startswith("/point/")


def check_files(directory, seed, clean):
    """Every check of a crash writer's directory; returns the number of complete outputs.

    ``clean``: the files were recovered or closed by a writer, so a plain h5py open must work,
    both indexes list every complete output and no dataset holds rows past the last output.
    Otherwise the file is opened in SWMR mode and an index may lack the last complete output
    (the writer died between its commit and the index update).
    """
    with h5py.File(directory / "tether.h5", "r", swmr=not clean) as h5:
        assert {key: h5.attrs[key] for key in crash.ATTRIBUTES} == crash.ATTRIBUTES
        data = loaded(h5)
    complete = len(data["/time"]) if "/time" in data else 0
    np.testing.assert_array_equal(data.get("/time", []), [0.5 * k for k in range(complete)])
    counts = np.array([crash.node_count(seed, k) for k in range(complete)], dtype=np.int64)
    node_offset = np.concatenate([[0], np.cumsum(counts)])
    cell_offset = np.concatenate([[0], np.cumsum(counts - 1)])
    if "/time" in data:
        np.testing.assert_array_equal(data["/node_offset"][:complete + 1], node_offset)
        np.testing.assert_array_equal(data["/cell_offset"][:complete + 1], cell_offset)
        if clean:
            assert len(data["/node_offset"]) == len(data["/cell_offset"]) == complete + 1
            for path, array in data.items():
                if path not in ("/time", "/node_offset", "/cell_offset"):
                    rows = node_offset if is_nodal(path) else cell_offset
                    assert len(array) == rows[-1], path
    for name in INDEX_NAMES:
        index_grids = grids(directory / name)
        if clean:
            assert len(index_grids) == complete, name
        else:
            assert len(index_grids) in (complete - 1, complete), (name, len(index_grids), complete)
        for k, grid in enumerate(index_grids):
            assert grid.get("Name") == f"step_{k:06d}"
            assert float(grid.find("Time").get("Value")) == 0.5 * k
            assert grid.find("Topology").get("NumberOfElements") == str(counts[k] - 1)
            values = expected(seed, k)
            found = elements(grid)
            assert sorted(found) == sorted(values), (name, k)
            for key, element in found.items():
                selection = resolve(element.find("DataItem"), data)
                assert selection.file_name == "tether.h5"
                # committed rows only: those of output k, which is below len(/time)
                offset = node_offset if is_nodal(selection.dataset) else cell_offset
                assert (selection.start, selection.start + selection.count) == \
                    (offset[k], offset[k + 1]), (name, k, key)
                np.testing.assert_array_equal(selection.values, values[key],
                                              err_msg=f"{name} {k} {key}")
    return complete


def plain_open_works(path):
    try:
        h5py.File(path, "r").close()
        return True
    except OSError as error:
        assert "already open for write" in str(error)
        return False


@pytest.mark.slow
@pytest.mark.parametrize("trial", range(len(KILL_DELAYS_S)))
def test_files_survive_kill_at_a_random_time(tmp_path, trial):
    """Kill the writer after a random delay; even trials then recover, odd ones resume
    directly (one output back) and write two more outputs."""
    seed = 1000 + trial
    proc = start_writer(tmp_path, seed)
    try:
        proc.wait(timeout=KILL_DELAYS_S[trial])
    except subprocess.TimeoutExpired:
        pass
    proc.send_signal(signal.SIGKILL)
    wait_killed(proc)

    complete = check_files(tmp_path, seed, clean=False)
    was_closed = plain_open_works(tmp_path / "tether.h5")
    print(f"trial {trial}: killed after {KILL_DELAYS_S[trial]:.2f} s, {complete} complete outputs, "
          f"tether.h5 {'closed' if was_closed else 'open for write'}")
    if trial % 2 == 0:
        assert recover(tmp_path) == complete
        assert plain_open_works(tmp_path / "tether.h5")
        assert check_files(tmp_path, seed, clean=True) == complete
    else:
        resume = max(complete - 1, 0)
        with TetherXdmfWriter(tmp_path, attributes=crash.ATTRIBUTES, resume_steps=resume) as writer:
            assert writer.n_steps == resume
            for k in (resume, resume + 1):
                writer.write(*crash.step(seed, k))
        assert check_files(tmp_path, seed, clean=True) == resume + 2


def probe_steps(seed, n_steps):
    """The crash writer's first outputs in the form of test_paraview.differences."""
    steps = []
    for k in range(n_steps):
        time, points, point_data, cell_data = crash.step(seed, k)
        steps.append({"time": time, "points": points, "point_data": point_data,
                      "cell_data": cell_data})
    return steps


@pytest.mark.parametrize("stage", ["open", "rows", "time"])
def test_killed_inside_a_write_is_recovered(tmp_path, stage):
    """The writer dies inside the write of output 3: as soon as it opened tether.h5 (``open``),
    after the rows are flushed (``rows``), or after ``/time`` (``time``: output 3 is complete
    but in no index yet)."""
    seed, k = 7, 3
    wait_killed(start_writer(tmp_path, seed, "--die-at", str(k), stage))

    assert not plain_open_works(tmp_path / "tether.h5")
    committed = {"open": k, "rows": k, "time": k + 1}[stage]
    assert check_files(tmp_path, seed, clean=False) == committed
    for name in INDEX_NAMES:
        assert len(grids(tmp_path / name)) == k
    with h5py.File(tmp_path / "tether.h5", "r", swmr=True) as h5:
        written = k + (stage != "open")       # outputs whose rows were written
        assert len(h5["geometry"]) == sum(crash.node_count(seed, j) for j in range(written))

    assert recover(tmp_path) == committed
    assert check_files(tmp_path, seed, clean=True) == committed
    before = {name: (tmp_path / name).read_bytes() for name in INDEX_NAMES}
    assert recover(tmp_path) == committed            # nothing left to do: the same indexes
    assert before == {name: (tmp_path / name).read_bytes() for name in INDEX_NAMES}


@pytest.mark.slow
@paraview_test
def test_paraview_reads_a_killed_run_only_after_recover(tmp_path):
    seed, k = 11, 3
    wait_killed(start_writer(tmp_path, seed, "--die-at", str(k), "rows"))
    steps = probe_steps(seed, k)
    for reader in READERS:
        probe, stderr = run_probe(tmp_path / INDEX[reader], reader, tmp_path, check=False)
        print(f"{reader} before recover: "
              f"{'pvbatch failed' if probe is None else differences(steps, probe)[0][:80]}")
        assert probe is None or differences(steps, probe) != [], reader
    recover(tmp_path)
    for reader in READERS:
        probe, stderr = run_probe(tmp_path / INDEX[reader], reader, tmp_path)
        assert differences(steps, probe) == [], reader
        assert "ERR|" not in stderr, stderr


def test_resume_continues_after_the_first_outputs(tmp_path):
    seed = 5
    with TetherXdmfWriter(tmp_path, attributes=crash.ATTRIBUTES) as writer:
        for k in range(5):
            writer.write(*crash.step(seed, k))
    # outputs 3 and 4 again with other node counts and values: the resumed run differs
    resumed = 6
    with TetherXdmfWriter(tmp_path, attributes={"version": "resumed"}, resume_steps=3) as writer:
        assert writer.n_steps == 3
        with pytest.raises(ValueError, match="greater than the previous"):
            writer.write(1.0, np.zeros((3, 3)), {}, {})
        for k in (3, 4):
            time, points, point_data, cell_data = crash.step(resumed, k)
            writer.write(time, points, point_data, cell_data)

    with h5py.File(tmp_path / "tether.h5", "r") as h5:
        assert h5.attrs["version"] == "resumed"
        assert h5.attrs["git_revision"] == crash.ATTRIBUTES["git_revision"]
        data = loaded(h5)
    np.testing.assert_array_equal(data["/time"], [0.0, 0.5, 1.0, 1.5, 2.0])
    assert len(data["/geometry"]) == data["/node_offset"][-1]
    for name in INDEX_NAMES:
        index_grids = grids(tmp_path / name)
        assert len(index_grids) == 5
        for k, grid in enumerate(index_grids):
            values = expected(seed if k < 3 else resumed, k)
            for key, element in elements(grid).items():
                np.testing.assert_array_equal(resolve(element.find("DataItem"), data).values,
                                              values[key], err_msg=f"{name} {k} {key}")
    assert [crash.node_count(resumed, k) for k in (3, 4)] != \
        [crash.node_count(seed, k) for k in (3, 4)]


def test_resume_refuses_missing_outputs(tmp_path):
    with TetherXdmfWriter(tmp_path) as writer:
        writer.write(*crash.step(1, 0))
    with pytest.raises(ValueError, match="holds 1 complete outputs"):
        TetherXdmfWriter(tmp_path, resume_steps=2)
    with pytest.raises(FileNotFoundError):
        TetherXdmfWriter(tmp_path / "elsewhere", resume_steps=0)


def test_failed_index_update_is_redone(tmp_path, monkeypatch):
    """A write whose heavy data was committed but whose index update failed (a full disk) is in
    no index; the next write uncommits it before overwriting its rows, so a crash in the middle
    of that next write (here an I/O error after the first dataset) loses it, not the file."""
    import tts_petsc.io.xdmf as xdmf
    seed = 3
    writer = TetherXdmfWriter(tmp_path, attributes=crash.ATTRIBUTES)
    writer.write(*crash.step(seed, 0))

    def full_disk(*args):
        raise OSError(28, "No space left on device")
    with monkeypatch.context() as patch:
        patch.setattr(xdmf, "_append_grid", full_disk)
        with pytest.raises(OSError, match="No space"):
            writer.write(*crash.step(seed + 1, 1))        # other values, never in an index
    assert writer.n_steps == 1

    put, calls = xdmf._put, []

    def failing_put(*args):
        calls.append(args)
        if len(calls) == 2:
            raise OSError(5, "Input/output error")
        put(*args)
    with monkeypatch.context() as patch:
        patch.setattr(xdmf, "_put", failing_put)
        with pytest.raises(OSError, match="Input/output"):
            writer.write(*crash.step(seed, 1))
    assert recover(tmp_path) == 1
    assert check_files(tmp_path, seed, clean=True) == 1

    for k in (1, 2):
        writer.write(*crash.step(seed, k))
    assert check_files(tmp_path, seed, clean=True) == 3


def test_batched_writes_give_the_files_of_one_write_per_output(tmp_path):
    """A writer that commits in batches (as a run's does, every 3 outputs here) commits nothing
    until a batch is full, then writes the same tether.h5 datasets and the same two indexes as
    a writer that commits every output: the batch is only a different schedule."""
    seed, n_outputs = 11, 8
    with TetherXdmfWriter(tmp_path / "each", attributes=crash.ATTRIBUTES) as writer:
        for k in range(n_outputs):
            writer.write(*crash.step(seed, k))
    batched = TetherXdmfWriter(tmp_path / "batched", attributes=crash.ATTRIBUTES, flush_every=3,
                               flush_seconds=1e9)
    committed = []
    for k in range(n_outputs):
        batched.write(*crash.step(seed, k))
        committed.append(batched.n_steps)
        for name in INDEX_NAMES:          # an index references exactly the committed outputs
            assert len(grids(tmp_path / "batched" / name)) == batched.n_steps
    batched.close()
    # The first output at once (it creates the datasets), then every third.
    assert committed == [1, 1, 1, 4, 4, 4, 7, 7]
    assert batched.n_steps == n_outputs
    with h5py.File(tmp_path / "each" / "tether.h5", "r") as a, h5py.File(tmp_path / "batched" / "tether.h5", "r") as b:
        one, other = loaded(a), loaded(b)
    assert one.keys() == other.keys()
    for key in one:
        np.testing.assert_array_equal(one[key], other[key], err_msg=key)
    for name in INDEX_NAMES:
        assert (tmp_path / "each" / name).read_text() == (tmp_path / "batched" / name).read_text()
