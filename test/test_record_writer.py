"""RecordWriter: recording on a background thread loses nothing on a clean stop."""

import threading

import pytest

from floating_bridge_twin.core.errors import RecordingError
from floating_bridge_twin.io.record_writer import RecordWriter
from floating_bridge_twin.io.mcap_read import read_messages
from floating_bridge_twin.io.recorder import McapRecorder


def _cdr_float64(v):
    """CDR of a std_msgs/Float64 from rclpy (what the node hands the writer)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    return serialize_message(Float64(data=float(v)))


def test_all_messages_written_in_order(tmp_path):
    """5000 messages put from the caller's thread are all in the file after close, in the
    order and with the log times they were put (read back by the project's reader and by
    rosbags)."""
    p = tmp_path / 'w.mcap'
    rec = McapRecorder(p)
    rec.register('x', 'std_msgs/msg/Float64')
    rec.open()
    w = RecordWriter(rec)
    for i in range(5000):
        assert w.put('x', _cdr_float64(float(i)), 1000 + i)
    assert w.close()
    rec.finish()
    got = list(read_messages(p))
    assert [m.log_time_ns for m in got] == list(range(1000, 6000))
    assert [m.message.data for m in got] == [float(i) for i in range(5000)]
    from rosbags.highlevel import AnyReader
    with AnyReader([p]) as reader:
        theirs = [(t, reader.deserialize(raw, c.msgtype).data)
                  for c, t, raw in reader.messages()]
    assert theirs == [(1000 + i, float(i)) for i in range(5000)]
    assert (w.written, w.dropped) == (5000, 0)
    assert not w.put('x', _cdr_float64(0.0), 1)      # closed: refused and counted
    assert w.dropped == 1


class _Failing:
    """A recorder whose disk fills up after three writes."""

    def __init__(self):
        self.n = 0

    def write(self, topic, raw, log_time_ns):
        self.n += 1
        if self.n > 3:
            raise RecordingError('disk full (test)')
        return True


def test_failure_reported_once_and_later_items_dropped():
    """A recorder error is reported once through on_error; the rest is dropped, counted."""
    errors = []
    done = threading.Event()
    w = RecordWriter(_Failing(), on_error=lambda e: (errors.append(e), done.set()))
    for i in range(10):
        w.put('x', b'', i)
    assert done.wait(5.0)
    assert w.close()
    assert len(errors) == 1 and 'disk full' in str(errors[0])
    assert w.written == 3 and w.dropped == 7


def test_full_queue_drops_instead_of_blocking():
    """With the writer blocked, puts beyond max_items return False at once and count."""
    gate = threading.Event()

    class Slow:
        def write(self, topic, raw, log_time_ns):
            gate.wait(5.0)
            return True

    w = RecordWriter(Slow(), max_items=5)
    results = [w.put('x', b'', i) for i in range(20)]
    assert results.count(False) >= 14 and w.dropped == results.count(False)
    gate.set()
    assert w.close()
    assert w.written + w.dropped == 20


def test_bad_size():
    """max_items below 1 is refused."""
    with pytest.raises(ValueError):
        RecordWriter(object(), max_items=0)


def test_batches_written_in_order_with_single_puts(tmp_path):
    """put_batch queues a list as one item: mixed with single puts, every message is in
    the file after close, in the order put; an empty batch is a no-op; a batch after
    close is refused and all its messages counted as dropped."""
    p = tmp_path / 'b.mcap'
    rec = McapRecorder(p)
    rec.register('x', 'std_msgs/msg/Float64')
    rec.open()
    w = RecordWriter(rec, max_items=10)
    i = 0
    for k in range(200):
        if k % 3:
            assert w.put_batch([('x', _cdr_float64(float(i + j)), 1000 + i + j)
                                for j in range(k % 7)])
            i += k % 7
        else:
            assert w.put('x', _cdr_float64(float(i)), 1000 + i)
            i += 1
        while w.pending >= 9:          # bounded queue: let the writer catch up
            threading.Event().wait(0.001)
    assert w.put_batch([])
    assert w.close()
    rec.finish()
    got = list(read_messages(p))
    assert [m.message.data for m in got] == [float(k) for k in range(i)]
    assert [m.log_time_ns for m in got] == list(range(1000, 1000 + i))
    assert (w.written, w.dropped) == (i, 0)
    assert not w.put_batch([('x', _cdr_float64(0.0), 1)] * 3) and w.dropped == 3
