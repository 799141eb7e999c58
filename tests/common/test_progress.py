"""The progress line: in place on a terminal, a line per tenth in a log, nothing for short runs."""

import io

from drake_sa.common.progress import ProgressLine, clock


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_clock():
    assert (clock(0), clock(61.4), clock(3725)) == ("00:00", "01:01", "1:02:05")


def test_a_log_gets_one_line_per_tenth():
    stream = io.StringIO()
    line = ProgressLine("trial", 30.0, stream, width=10,
                        describe=lambda t, _: f"{t:.1f}/30 s simulated")
    for step in range(1, 1501):
        line.update(step * 0.02)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 11  # the first update, then at each tenth
    assert lines[0].startswith("trial [..........] 0.0/30 s simulated")
    assert lines[1].startswith("trial [#.........] 3.0/30 s simulated")
    assert lines[-1].startswith("trial [##########] 30.0/30 s simulated") and "ETA 00:00" in lines[-1]


def test_a_terminal_line_is_rewritten_and_ended():
    stream = Terminal()
    line = ProgressLine("study", 3, stream, min_interval=0.0)
    for done in (1, 2, 3):
        line.update(done)
    text = stream.getvalue()
    assert text.count("\r") == 3 and text.endswith("\n") and "3/3" in text


def test_a_short_run_prints_nothing():
    stream = io.StringIO()
    line = ProgressLine("trial", 10.0, stream, delay=60.0)
    for t in range(1, 11):
        line.update(float(t))
    line.close()
    assert stream.getvalue() == ""
