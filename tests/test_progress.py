import io
import re

from compliant.progress import progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_writes_one_line_per_finished_item_off_a_terminal():
    stream = io.StringIO()
    seen = []
    for item in progress(range(3), "work", stream=stream, interval=0.0):
        seen.append(item)
        # The line of an item comes once the loop has moved past it, never before.
        assert stream.getvalue().count("\n") == len(seen) - 1
    assert seen == [0, 1, 2]
    lines = stream.getvalue().splitlines()
    assert [re.sub(r"\(.*\)", "", line).strip() for line in lines] == [
        "work: 1/3",
        "work: 2/3",
        "work: 3/3",
    ]
    assert all(re.search(r"\(\d+\.\d s\)$", line) for line in lines)
    assert "\r" not in stream.getvalue() and "█" not in stream.getvalue()


def test_progress_counts_an_iterator_without_a_length():
    stream = io.StringIO()
    assert list(progress(iter("ab"), "letters", stream=stream, interval=0.0)) == ["a", "b"]
    assert [line.split(" (")[0] for line in stream.getvalue().splitlines()] == [
        "letters: 1",
        "letters: 2",
    ]


def test_progress_draws_counts_on_a_terminal():
    stream = Terminal()
    assert list(progress([5, 6], "work", stream=stream)) == [5, 6]
    text = stream.getvalue()
    assert "work" in text and "2/2" in text and text.endswith("\n")
    # One line redrawn in place: a terminal gets no line per item.
    assert text.count("\n") == 1 and "\r" in text


def test_progress_off_a_terminal_writes_quick_items_in_one_line_and_always_the_last():
    stream = io.StringIO()
    assert list(progress(range(50), "tasks", stream=stream, interval=60.0)) == list(range(50))
    assert [line.split(" (")[0] for line in stream.getvalue().splitlines()] == ["tasks: 50/50"]
    # Without a length the last count is written once the loop ends.
    stream = io.StringIO()
    assert len(list(progress(iter(range(7)), "tasks", stream=stream, interval=60.0))) == 7
    assert [line.split(" (")[0] for line in stream.getvalue().splitlines()] == ["tasks: 7"]


def test_progress_lines_writes_log_lines_on_a_terminal_too():
    from compliant.progress import progress_lines

    stream = Terminal()
    with progress_lines():
        assert list(progress([5, 6], "work", stream=stream, interval=0.0)) == [5, 6]
    assert "\r" not in stream.getvalue() and "work: 2/2" in stream.getvalue()
    stream = Terminal()
    list(progress([5, 6], "work", stream=stream))  # outside the block: the bar again
    assert "\r" in stream.getvalue()
