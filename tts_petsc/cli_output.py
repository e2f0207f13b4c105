"""The output directory of ``tts-petsc run`` and ``sweep``: checked before anything is written,
created, locked and (with ``--force``) emptied of an earlier run's files on rank 0, and undone
again if the program stops before the run starts.

One owner per directory (:mod:`tts_petsc.io.ownership`): the lock is taken before anything there
is created, truncated or removed, and held until the process ends.  Every refusal is a
:class:`~tts_petsc.cli_agree.Refusal` naming the option, the path and the fix.
"""

import os
from pathlib import Path

from .cli_agree import Refusal
from .io.ownership import busy_message, shown

RESULT_FILES = ("result.h5", "tether.xdmf", "tether_xdmf2.xdmf", "tether.h5", "checkpoint.h5")
#: What ``--force`` removes besides :data:`RESULT_FILES`: the temporary files of an earlier run's
#: atomic writes (a run killed while it wrote one leaves it behind).
LEFTOVERS = ("checkpoint.h5.tmp", "result.h5.tmp", "result.h5.recover", "tether.h5.tmp", "tether.xdmf.tmp",
             "tether_xdmf2.xdmf.tmp")


def check_output(text: str, force: bool, locked=False) -> Path:
    """The output directory, if a run may write its results there; raises `Refusal` otherwise.

    Creates and changes nothing.  Refused: an empty name, a name that is not UTF-8; a path that
    exists and is not a directory (or a dangling link); a directory, or the nearest existing
    ancestor of a new one, that is not writable (``os.access``: as root only a read-only file
    system is); a directory whose lock a live process holds (unless ``locked``: this process
    holds it); result files that exist without ``--force``, or that are not regular files (a
    directory, a symbolic link, even with ``--force``: the run must not write elsewhere through
    it).
    """
    if not text.strip():
        raise Refusal(f"-o {text!r}: the output directory name is empty")
    check_name("-o", text)
    directory = Path(text)
    if directory.is_symlink() and not directory.exists():
        raise Refusal(f"-o {directory}: a dangling symbolic link (to {os.readlink(directory)})")
    if directory.exists():
        if not directory.is_dir():
            raise Refusal(f"-o {directory}: exists and is not a directory; choose a directory")
        if not os.access(directory, os.W_OK | os.X_OK):
            raise Refusal(f"-o {directory}: the directory is not writable")
        busy = None if locked else busy_message(directory)
        if busy is not None:
            raise Refusal(f"-o {busy}")
        for name in RESULT_FILES:
            path = directory / name
            if path.is_symlink():
                dangling = "" if path.exists() else "dangling "
                raise Refusal(f"{path} is a {dangling}symbolic link (to {os.readlink(path)}); "
                               f"results are not written through links: remove it or choose "
                               f"another -o directory")
            if not path.exists():
                continue
            if not path.is_file():
                raise Refusal(f"{path} exists and is not a regular file: remove it or choose "
                               f"another -o directory")
            if not force:
                raise Refusal(f"{path} exists: choose another -o directory, or add --force to "
                               f"overwrite it")
            if not os.access(path, os.W_OK):
                raise Refusal(f"{path} exists and is not writable")
        return directory
    ancestor = next(p for p in directory.absolute().parents if p.exists())
    if not ancestor.is_dir():
        raise Refusal(f"-o {directory}: cannot create the output directory: {ancestor} is not "
                       f"a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise Refusal(f"-o {directory}: cannot create the output directory: {ancestor} is not "
                       f"writable")
    return directory


def check_name(option, text) -> None:
    """Refuse a directory name that is not UTF-8 (its bytes reach the program as surrogates,
    which cannot be printed, nor stored in the HDF5 attributes and JSON that name it)."""
    try:
        str(text).encode("utf-8")
    except UnicodeEncodeError:
        raise Refusal(f"{option} {shown(text)}: the name is not valid UTF-8 (bytes shown as \\xNN); "
                       f"choose a UTF-8 name") from None


#: Undo what the program did to the output directory before the run started (a refusal or an
#: interrupt at that point leaves the directory as it was, or removes it if it made it).
_undo = []


def undo_setup():
    """Undo, last first, what the program did to the output directory (an interrupt or a refusal
    before the run started)."""
    while _undo:
        try:
            _undo.pop()()
        except OSError:
            pass


def clear_undo():
    """From here on the run owns what it wrote: nothing is undone any more."""
    _undo.clear()


def take_output(directory: Path, force: bool) -> None:
    """Create ``directory`` (parents too), take its lock (:mod:`tts_petsc.io.ownership`), check it
    again under the lock (another run may have written it since the first check) and, with
    ``force``, remove the earlier run's files, checkpoint included.  Rank 0, before the run."""
    made = []
    for path in [directory, *directory.absolute().parents]:
        if path.exists():
            break
        made.append(path)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise Refusal(f"-o {directory}: cannot create the output directory "
                       f"({error.strerror})") from None

    def remove_made():
        for path in made:
            path.rmdir()
    _undo.append(remove_made)
    lock = lock_directory(directory, "-o ")
    _undo.append(lambda: lock.release(remove=bool(made)))
    check_output(str(directory), force, locked=True)
    if force:
        for name in RESULT_FILES + LEFTOVERS:
            path = directory / name
            if path.is_file() or path.is_symlink():
                try:
                    path.unlink()
                except OSError as error:
                    raise Refusal(f"--force: cannot remove {path} ({error.strerror})") from None


#: The locks this process holds (released by the kernel when it ends).
_locks = []


def lock_directory(directory, prefix, verb="is being written"):
    """Take ``directory``'s lock for this process; a `Refusal` (message starting ``prefix``) if a
    live process holds it or it cannot be taken."""
    from .io.ownership import DirectoryBusy, DirectoryLock
    try:
        lock = DirectoryLock(directory, verb)
    except DirectoryBusy as error:
        raise Refusal(prefix + str(error)) from None
    except OSError as error:
        raise Refusal(f"{prefix}{shown(directory)}: cannot lock the directory "
                       f"({error.strerror or error})") from None
    _locks.append(lock)
    return lock


def check_restart_directory(text) -> Path:
    """The directory of ``--restart``, locked (rank 0): refused if it is not a directory or a
    live run owns it.  Its files are checked by :func:`tts_petsc.driver.restart`."""
    check_name("--restart", text)
    directory = Path(text)
    if not text.strip():
        raise Refusal(f"--restart {text!r}: the directory name is empty")
    if not directory.is_dir():
        what = "does not exist" if not directory.exists() else "is not a directory"
        raise Refusal(f"--restart {shown(directory)}: {what}; give the output directory of the run to continue")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise Refusal(f"--restart {shown(directory)}: the directory is not writable")
    lock_directory(directory, "--restart ")
    return directory


def own_sweep_directory(text, sweep, force) -> Path:
    """The sweep's directory, checked (:func:`~tts_petsc.sweep.summary.check_directory`), created
    and locked: one sweep (or run) writes there at a time (rank 0)."""
    from .sweep.summary import check_directory
    check_name("-o", text)
    busy = busy_message(text) if os.path.isdir(text) else None
    if busy is not None:
        raise Refusal(f"-o {busy}")
    directory = check_directory(text, sweep, force)
    made = not directory.exists()
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise Refusal(f"-o {directory}: cannot create the output directory ({error.strerror})") from None
    lock = lock_directory(directory, "-o ")
    if made:
        _undo.append(lambda: (lock.release(remove=True), directory.rmdir()))
    return check_directory(text, sweep, force)        # again, under the lock

