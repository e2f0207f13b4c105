"""What every ``tts-petsc bench`` study prints: lines on rank 0, the machine and software lines,
and the rows of the tables of fixed-step and error-controlled runs (README "Benchmarks" shows
them); and a table written into README between its ``<!-- NAME -->`` markers
(:func:`write_readme_table`), so that a benchmark's table is written by its command."""
from __future__ import annotations

import os
import platform
from pathlib import Path

import numpy as np
from petsc4py import PETSc

from ..cli_agree import Refusal
from .runs import Run, alpha_error, position_error

COLUMNS = ("study", "integrator", "dt s", "elements", "wall s", "steps", "max|d alpha| deg",
           "|E-E0-W| J", "max|dX| m")
_WIDTHS = (10, 10, 6, 8, 8, 7, 16, 11, 10)
#: Columns of the error-controlled rows (``time.tolerance``): the tolerance promises max|dX|.
ADAPT_COLUMNS = ("study", "integrator", "tol m", "dt_max s", "wall s", "steps", "rejected", "max|dX| m",
                 "max|d alpha| deg", "|E-E0-W| J")
_ADAPT_WIDTHS = (10, 10, 6, 8, 8, 7, 8, 10, 16, 11)


def readme_table_parts(readme: Path, marker: str) -> tuple[str, str]:
    """The text of ``readme`` up to the line ``<!-- MARKER -->`` (included) and from the line
    ``<!-- /MARKER -->`` on: where a benchmark's table goes.  Without both, a
    :class:`~tts_petsc.cli_agree.Refusal` naming them (exit 2)."""
    start, end = f"<!-- {marker} -->\n", f"<!-- /{marker} -->"
    try:
        content = Path(readme).read_text()
    except OSError as error:
        raise Refusal(f"--write-readme: cannot read {readme}: {error.strerror}") from None
    head, found, rest = content.partition(start)
    _, found_end, tail = rest.partition(end)
    if not (found and found_end):
        raise Refusal(f"--write-readme: {readme} has no lines {start.strip()} ... {end}; "
                      f"add them where the table goes")
    return head + start, end + tail


def write_readme_table(readme: Path, marker: str, text: str) -> None:
    """Replace what stands between the lines ``<!-- MARKER -->`` and ``<!-- /MARKER -->`` of
    ``readme`` with ``text``, on rank 0: a benchmark's table is written by its command, not
    retyped."""
    head, tail = readme_table_parts(readme, marker)
    if PETSc.COMM_WORLD.rank == 0:
        Path(readme).write_text(f"{head}{text.rstrip()}\n{tail}")


def print_rank0(*args):
    """`print` on rank 0 of ``COMM_WORLD`` only, flushed."""
    if PETSc.COMM_WORLD.rank == 0:
        print(*args, flush=True)


def machine_lines() -> list[str]:
    """nproc, CPU model and library versions, one item a line."""
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        nproc = len(os.sched_getaffinity(0))
    except AttributeError:
        nproc = os.cpu_count()
    import petsc4py
    petsc = ".".join(str(v) for v in PETSc.Sys.getVersion())
    return [f"machine: {nproc} cores available ({os.cpu_count()} online), {cpu}, {platform.machine()}, "
            f"{platform.system()} {platform.release()}",
            f"software: Python {platform.python_version()}, numpy {np.__version__}, PETSc {petsc}, "
            f"petsc4py {petsc4py.__version__}, {PETSc.COMM_WORLD.size} MPI rank(s)"]


def _cell(value, spec):
    """``value`` formatted by ``spec``; ``"-"`` for None or a non-finite float."""
    if value is None:
        return "-"
    if isinstance(value, float) and not np.isfinite(value):
        return "-"
    return format(value, spec)


def table_header() -> str:
    """The header of the fixed-step table (`COLUMNS`)."""
    return "  ".join(name.rjust(w) if i >= 2 else name.ljust(w)
                     for i, (name, w) in enumerate(zip(COLUMNS, _WIDTHS)))


def table_row(run: Run, error_deg, note: str = "", position_m=None) -> str:
    """A row of the fixed-step table: ``run``'s label and cost, its libration error ``error_deg``
    (deg) or ``note``, its position error ``position_m`` (m)."""
    lab = run.label
    cells = [lab["study"], lab["integrator"], _cell(float(lab["dt"]), "g"), str(lab["elements"]),
             _cell(run.wall, ".2f"), str(run.steps) if not run.error else f"{run.steps}!",
             note or _cell(float(error_deg), ".3e"), _cell(run.energy_residual, ".3e"),
             "-" if note else _cell(position_m, ".3e")]
    line = "  ".join(c.rjust(w) if i >= 2 else c.ljust(w) for i, (c, w) in enumerate(zip(cells, _WIDTHS)))
    if run.error:
        line += f"   FAILED: {run.error}"
    return line


def adapt_header() -> str:
    """The header of the error-controlled table (`ADAPT_COLUMNS`)."""
    return "  ".join(name.rjust(w) if i >= 2 else name.ljust(w)
                     for i, (name, w) in enumerate(zip(ADAPT_COLUMNS, _ADAPT_WIDTHS)))


def adapt_row(run: Run, ref: Run) -> str:
    """A row of an error-controlled run (``run.label``: tolerance, dt_max) against ``ref``."""
    lab = run.label
    cells = [lab["study"], lab["integrator"], _cell(float(lab["tolerance"]), "g"), _cell(float(lab["dt_max"]), "g"),
             _cell(run.wall, ".2f"), str(run.steps) if not run.error else f"{run.steps}!", str(run.rejections),
             _cell(position_error(run, ref), ".3e"), _cell(float(alpha_error(run, ref).max()), ".3e"),
             _cell(run.energy_residual, ".3e")]
    line = "  ".join(c.rjust(w) if i >= 2 else c.ljust(w) for i, (c, w) in enumerate(zip(cells, _ADAPT_WIDTHS)))
    if run.error:
        line += f"   FAILED: {run.error}"
    return line
