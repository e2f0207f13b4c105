"""What every ``tts-petsc bench`` study prints: lines on rank 0, the machine and software lines,
and the rows of the tables of fixed-step and error-controlled runs; and, with ``--markdown
FILE`` (:func:`markdown_report`), the same report as a Markdown fragment, its tables as tables,
so that the manual's benchmark tables are written by their command, never typed in.  A table
line is printed as fixed-width text and carries its cells (:func:`table_line`)."""
from __future__ import annotations

import contextlib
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


class Line(str):
    """A printed line of a table that also carries its ``cells`` (for ``--markdown``); a
    ``header`` line starts a new table."""
    cells: tuple = ()
    header: bool = False


def table_line(text: str, cells, header: bool = False) -> Line:
    """``text`` as printed, with the table cells it shows (:class:`Line`); an empty ``text``
    is not printed (a header the fixed-width text does without)."""
    out = Line(text)
    out.cells, out.header = tuple(str(c).strip() for c in cells), header
    return out


#: What the benchmark running inside :func:`markdown_report` has printed (None: not kept).
_KEPT = None
#: Where in it the summary starts (:func:`summary_follows`; None: no summary marked).
_SUMMARY_AT = None


def print_rank0(*args):
    """`print` on rank 0 of ``COMM_WORLD`` only, flushed; inside :func:`markdown_report`, also
    kept for its Markdown."""
    if _KEPT is not None:
        _KEPT.append(args[0] if len(args) == 1 and isinstance(args[0], Line) else " ".join(map(str, args)))
    if len(args) == 1 and isinstance(args[0], Line) and not args[0]:
        return                                    # a header for the Markdown only
    if PETSc.COMM_WORLD.rank == 0:
        print(*args, flush=True)


def markdown_row(cells) -> str:
    """``cells`` as a markdown table row (a ``|`` or a line break inside a cell escaped)."""
    return "| " + " | ".join(str(c).replace("|", "\\|").replace("\n", " ") for c in cells) + " |"


class _Block(list):
    """Lines of one Markdown block; ``raw``: table rows printed as Markdown already."""
    raw = False


def markdown(printed) -> str:
    """What a benchmark printed (text lines and :class:`Line` s) as Markdown: each text line a
    paragraph, table lines a table (a row printed without its header gets an empty one), and
    lines that are Markdown table rows already kept together."""
    blocks, table = [], None
    for item in printed:
        if isinstance(item, Line) and item.cells:
            if item.header or table is None:
                table = _Block([markdown_row(item.cells if item.header else [""] * len(item.cells)),
                                markdown_row(["---"] * len(item.cells))])
                blocks.append(table)
                if item.header:
                    continue
            table.append(markdown_row(item.cells))
            continue
        table = None
        text = str(item).strip()
        if not text:
            continue
        if text.startswith("|") and blocks and blocks[-1].raw:
            blocks[-1].append(text)
            continue
        block = _Block([text])
        block.raw = text.startswith("|")
        blocks.append(block)
    return "\n\n".join("\n".join(b) for b in blocks) + "\n"


def check_markdown_path(path) -> Path:
    """``--markdown FILE``: a file in a writable directory that exists (checked before the
    runs); else a :class:`~tts_petsc.cli_agree.Refusal` naming it (exit 2)."""
    path = Path(path)
    folder = path.parent
    if path.is_dir():
        raise Refusal(f"--markdown {path}: is a directory; give a file name, e.g. {path / 'bench.md'}")
    if not folder.is_dir():
        raise Refusal(f"--markdown {path}: no directory {folder}; create it or choose another file")
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise Refusal(f"--markdown {path}: not writable; choose another file")
    return path


def summary_follows():
    """Mark what the benchmark prints from here on as its summary: what ``--markdown FILE`` puts
    between FILE's markers (:func:`markdown_report`)."""
    global _SUMMARY_AT
    if _KEPT is not None:
        _SUMMARY_AT = len(_KEPT)


def markers(name: str) -> tuple[str, str]:
    """The comments between which ``--markdown FILE`` puts bench ``name``'s summary in FILE."""
    return f"<!-- bench {name}: written by tts-petsc bench {name} -->", f"<!-- /bench {name} -->"


def spliced(old: str, name: str, command: str, summary: str) -> str | None:
    """``old`` with its text between :func:`markers` of ``name`` replaced by the machine line and
    ``summary``, or None if ``old`` has not both markers in that order."""
    begin, end = markers(name)
    start, stop = old.find(begin), old.find(end)
    if start < 0 or stop < start:
        return None
    machine = machine_lines()[0]
    body = f"\n<!-- `{command}` replaces what is between these markers -->\n\n{machine}\n\n{summary}\n"
    return old[:start + len(begin)] + body + old[stop:]


def markdown_paths(value) -> list:
    """``--markdown``'s files as a list: None, one file name, or a list of them."""
    return [] if value is None else [value] if isinstance(value, (str, Path)) else list(value)


@contextlib.contextmanager
def markdown_report(paths, command: str, name: str = ""):
    """Keep what the benchmark inside prints and write it as a Markdown fragment to each of
    ``paths`` (a file name or a list of them) at the end (rank 0), headed by a comment naming
    ``command``; None or empty: nothing kept.  A file that holds the :func:`markers` of bench
    ``name`` (README.md) keeps the rest of its text: only the summary (:func:`summary_follows`)
    and the machine go between them."""
    global _KEPT, _SUMMARY_AT
    paths = markdown_paths(paths)
    if not paths:
        yield
        return
    paths = [check_markdown_path(path) for path in paths]
    _KEPT, _SUMMARY_AT = [], None
    try:
        yield
        report = f"<!-- written by `{command}`: run it again to update -->\n\n" + markdown(_KEPT)
        summary = markdown(_KEPT[_SUMMARY_AT:]).rstrip() if _SUMMARY_AT is not None else None
    finally:
        _KEPT = None
    for path in paths:
        old = path.read_text() if summary is not None and path.is_file() else ""
        inside = spliced(old, name, command, summary) if old else None
        if PETSc.COMM_WORLD.rank == 0:
            try:
                path.write_text(report if inside is None else inside)
            except OSError as error:
                raise Refusal(f"--markdown {path}: cannot write it: {error.strerror}") from None
        print_rank0(f"{command}: Markdown written to {path}" + ("" if inside is None else " (its summary section)"))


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


def fixed_width(cells, widths, left: int = 2) -> str:
    """``cells`` padded to ``widths``, joined by two spaces: the first ``left`` left-aligned,
    the others right-aligned."""
    return "  ".join(c.ljust(w) if i < left else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))


def table_header() -> Line:
    """The header of the fixed-step table (`COLUMNS`)."""
    return table_line(fixed_width(COLUMNS, _WIDTHS), COLUMNS, header=True)


def _failed(cells, widths, run: Run) -> Line:
    """A row, and the reason of a failed ``run`` after it (in its last cell for Markdown)."""
    if not run.error:
        return table_line(fixed_width(cells, widths), cells)
    return table_line(fixed_width(cells, widths) + f"   FAILED: {run.error}", cells[:-1] + [f"{cells[-1]} FAILED: {run.error}"])


def table_row(run: Run, error_deg, note: str = "", position_m=None) -> Line:
    """A row of the fixed-step table: ``run``'s label and cost, its libration error ``error_deg``
    (deg) or ``note``, its position error ``position_m`` (m)."""
    lab = run.label
    cells = [lab["study"], lab["integrator"], _cell(float(lab["dt"]), "g"), str(lab["elements"]),
             _cell(run.wall, ".2f"), str(run.steps) if not run.error else f"{run.steps}!",
             note or _cell(float(error_deg), ".3e"), _cell(run.energy_residual, ".3e"),
             "-" if note else _cell(position_m, ".3e")]
    return _failed(cells, _WIDTHS, run)


def adapt_header() -> Line:
    """The header of the error-controlled table (`ADAPT_COLUMNS`)."""
    return table_line(fixed_width(ADAPT_COLUMNS, _ADAPT_WIDTHS), ADAPT_COLUMNS, header=True)


def adapt_row(run: Run, ref: Run) -> Line:
    """A row of an error-controlled run (``run.label``: tolerance, dt_max) against ``ref``."""
    lab = run.label
    cells = [lab["study"], lab["integrator"], _cell(float(lab["tolerance"]), "g"), _cell(float(lab["dt_max"]), "g"),
             _cell(run.wall, ".2f"), str(run.steps) if not run.error else f"{run.steps}!", str(run.rejections),
             _cell(position_error(run, ref), ".3e"), _cell(float(alpha_error(run, ref).max()), ".3e"),
             _cell(run.energy_residual, ".3e")]
    return _failed(cells, _ADAPT_WIDTHS, run)
