"""The user cache: content keys and writes that two runs can make at once."""

from __future__ import annotations

import threading

import pytest

from hom.cache import content_key, write_atomic


def test_content_key_depends_on_content_and_order():
    assert content_key("a", "b") == content_key("a", "b")
    assert content_key("a", "b") != content_key("b", "a")
    assert content_key("ab") != content_key("a", "b")  # lengths are part of the key


def test_two_writers_of_one_entry_both_succeed(tmp_path):
    """Two writers interleaved on one file (as two `hom run` on a fresh cache): each writes
    its own temporary file, neither move finds its file gone, the entry is whole, and no
    temporary file is left (with one shared temporary name the first move took the other's
    file away: FileNotFoundError)."""
    path = tmp_path / "part_003.obj"
    first_written, second_done = threading.Event(), threading.Event()
    errors: list[BaseException] = []

    def slow(p):
        p.write_text("first\n")
        first_written.set()
        second_done.wait(5.0)  # the other writer writes and moves meanwhile

    def run_first():
        try:
            write_atomic(path, slow)
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    t = threading.Thread(target=run_first)
    t.start()
    assert first_written.wait(5.0)
    write_atomic(path, lambda p: p.write_text("second\n"))
    second_done.set()
    t.join(5.0)
    assert not errors, errors
    assert path.read_text() in ("first\n", "second\n")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["part_003.obj"]


def test_a_failed_write_leaves_nothing(tmp_path):
    path = tmp_path / "parts.npz"

    def broken(p):
        p.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_atomic(path, broken)
    assert list(tmp_path.iterdir()) == []
