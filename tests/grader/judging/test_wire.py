"""Frames between the judge and the student process (grader/judging/wire.py): bounded before anything
is allocated or parsed, and every malformed frame a WireError (or EOFError), never a crash."""

import os
import struct
import threading

import numpy as np
import pytest

from grader.judging import wire


def _pipe_with(data: bytes) -> int:
    """The read end of a pipe that holds ``data`` and is then closed for writing."""
    r, w = os.pipe()

    def feed():
        try:
            os.write(w, data) if len(data) < 60000 else [os.write(w, data[i:i + 60000]) for i in range(0, len(data), 60000)]
        except BrokenPipeError:
            pass
        finally:
            os.close(w)

    threading.Thread(target=feed, daemon=True).start()
    return r


def _read(data: bytes):
    r = _pipe_with(data)
    try:
        return wire.read_frame(r)
    finally:
        os.close(r)


def test_a_frame_comes_back_as_written():
    r, w = os.pipe()
    wire.write_frame(w, {"op": "call", "n": [1, 2.5, None, "x"]}, [b"abc", b"de"])
    os.close(w)
    assert wire.read_frame(r) == ({"op": "call", "n": [1, 2.5, None, "x"]}, b"abcde")
    os.close(r)


def test_a_header_over_its_limit_is_refused_before_it_is_read():
    # only the 8 bytes of lengths are sent: the judge must refuse from them alone, without waiting or allocating
    head = struct.pack("<II", wire.MAX_HEADER_BYTES + 1, 0)
    with pytest.raises(wire.WireError, match="limits"):
        _read(head)


def test_a_frame_over_its_limit_is_refused_before_it_is_read():
    with pytest.raises(wire.WireError, match="limits"):
        _read(struct.pack("<II", 10, wire.MAX_FRAME_BYTES))


def test_a_header_at_its_limit_is_read():
    body = b'{"s":"' + b"x" * (wire.MAX_HEADER_BYTES - 8) + b'"}'
    assert len(body) == wire.MAX_HEADER_BYTES
    header, payload = _read(struct.pack("<II", len(body), 0) + body)
    assert len(header["s"]) == wire.MAX_HEADER_BYTES - 8 and payload == b""


@pytest.mark.parametrize("body", [
    b"\xff\xfe\x00",  # not text
    b"{not json",
    b"[" * 100000 + b"]" * 100000,  # nesting deeper than the parser's recursion
    b'{"n": ' + b"9" * (wire.MAX_INT_DIGITS + 1) + b"}",  # a number over the digit limit
], ids=["bytes", "not-json", "deep", "huge-int"])
def test_an_unreadable_header_is_a_wire_error(body):
    with pytest.raises(wire.WireError, match="unreadable header"):
        _read(struct.pack("<II", len(body), 0) + body)


def test_a_header_that_is_not_an_object_is_a_wire_error():
    with pytest.raises(wire.WireError, match="not an object"):
        _read(struct.pack("<II", 2, 0) + b"[]")


def test_an_integer_at_the_digit_limit_is_read():
    n = "9" * wire.MAX_INT_DIGITS
    body = ('{"n": ' + n + "}").encode()
    assert _read(struct.pack("<II", len(body), 0) + body)[0]["n"] == int(n)


def test_a_frame_cut_short_is_the_end_of_the_channel():
    with pytest.raises(EOFError):
        _read(struct.pack("<II", 10, 0) + b'{"a"')
    with pytest.raises(EOFError):
        _read(struct.pack("<I", 10))


def test_the_wait_callback_may_stop_a_read():
    r, w = os.pipe()  # nothing ever comes

    def wait():
        raise TimeoutError("budget")

    with pytest.raises(TimeoutError):
        wire.read_frame(r, wait)
    os.close(r)
    os.close(w)


def test_values_nested_deeper_than_the_limit_are_refused():
    deep = []
    for _ in range(wire.MAX_DEPTH + 2):
        deep = [deep]
    with pytest.raises(wire.WireError):
        wire.Encoder().value(deep)
    shallow = []
    for _ in range(wire.MAX_DEPTH - 2):
        shallow = [shallow]
    wire.Encoder().value(shallow)  # within the limit: encoded


def test_an_array_whose_bytes_do_not_match_its_shape_is_refused():
    enc = wire.Encoder()
    node = enc.value(np.arange(6, dtype=np.float64))
    payload = b"".join(enc.payload)
    assert np.array_equal(wire.TrustedDecoder(payload).value(node), np.arange(6.0))
    with pytest.raises(wire.WireError):
        wire.AnswerDecoder(payload[:-8], []).value(node)
