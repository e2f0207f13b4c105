"""``tts-petsc bench NAME --markdown FILE``: the report a benchmark prints, as a Markdown fragment
whose tables are the printed tables (the manual includes such files; nothing is typed in)."""
import re

from tts_petsc import bench
from tts_petsc.bench.tables import markdown, table_line as line
from commands import one_error_line, run_program


def test_printed_tables_become_markdown_tables_and_text_paragraphs():
    printed = ["title", "", line("a    b|c", ("a", "b|c"), header=True), line("1    2", ("1", "2")),
               "between", line("3    4", ("3", "4")), "| x | y |", "| --- | --- |", "| 5 | 6 |",
               line("", ("quantity", "value"), header=True), line("wall   1 s", ("wall", "1 s"))]
    assert markdown(printed) == (
        "title\n\n| a | b\\|c |\n| --- | --- |\n| 1 | 2 |\n\nbetween\n\n"
        "|  |  |\n| --- | --- |\n| 3 | 4 |\n\n"                     # a row printed without its header
        "| x | y |\n| --- | --- |\n| 5 | 6 |\n\n"                     # rows printed as Markdown already
        "| quantity | value |\n| --- | --- |\n| wall | 1 s |\n")


def test_case2_writes_its_report_with_every_printed_table(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(bench.SCALE_ENV, "0.002")                  # 19.6 s of Case 2
    page = tmp_path / "case2.md"
    bench.main("case2", markdown=str(page))
    out = capsys.readouterr().out
    text = page.read_text()
    assert text.startswith(f"<!-- written by `tts-petsc bench case2 --markdown {page}`")
    tables = re.findall(r"^\| (.*?) \|\n\| ---", text, re.M)
    assert tables == ["quantity | value", "event | count | time s | % wall | us/call | contains",
                      "line | whole run | t < 9000 s",
                      "run | steps | rejected | wall s | max\\|d alpha\\| deg | max\\|dX\\| m"]
    for event in bench.LOG_EVENTS:                                # each printed event row is a table row
        count = re.search(rf"^\s+{event}\s+(\d+)\s", out, re.M).group(1)
        assert re.search(rf"^\| (&emsp;)*{event} \| {count} \| [\d.]+ \|", text, re.M), event
    assert re.search(r"^\| main-climber \| [\d.e+-]+ deg \| [\d.e+-]+ deg \|$", text, re.M)
    assert "\n\nmachine: " in text and f"Markdown written to {page}" in out


def test_markdown_refusals_are_one_line_before_any_run(tmp_path):
    line_ = one_error_line(run_program("scaling", "--markdown", tmp_path / "s.md", command="bench"))
    assert "bench scaling --markdown: only bench case2" in line_
    done = run_program("case2", "--markdown", tmp_path / "no" / "case2.md", command="bench")
    assert f"--markdown {tmp_path / 'no' / 'case2.md'}: no directory {tmp_path / 'no'}" in one_error_line(done)
    assert "bench case2" not in done.stdout                        # refused before the runs
    done = run_program("hanging", command="bench", env={bench.SCALE_ENV: "fast"})
    assert "TTS_BENCH_SCALE='fast': must be a positive number" in one_error_line(done)


def test_a_file_with_a_benchmarks_markers_gets_its_summary_between_them_and_keeps_the_rest():
    from tts_petsc.bench.tables import markers, spliced
    begin, end = markers("peers")
    old = f"# Title\n\nbefore\n\n{begin}\nold table\n{end}\n\nafter\n"
    new = spliced(old, "peers", "tts-petsc bench peers --markdown README.md", "| a |\n| --- |\n| 1 |")
    assert new.startswith(f"# Title\n\nbefore\n\n{begin}\n") and new.endswith(f"{end}\n\nafter\n")
    assert "old table" not in new and "| a |\n| --- |\n| 1 |\n" in new and "\nmachine: " in new
    assert spliced(new, "peers", "x", "| b |").count(begin) == 1          # again: replaced, not nested
    assert spliced(old, "ranks", "x", "| b |") is None                     # another benchmark's markers
    assert spliced(f"{end}\n{begin}\n", "peers", "x", "| b |") is None     # out of order


def test_readme_holds_the_markers_of_the_benchmarks_it_shows():
    from commands import REPO
    from tts_petsc.bench.tables import markers
    text = (REPO / "README.md").read_text()
    for name in ("peers", "ranks"):
        begin, end = markers(name)
        assert text.count(begin) == text.count(end) == 1 and text.index(begin) < text.index(end), name
