"""The pty seam itself: sync() drains everything written so far; unplug() hangs the port up."""
import os

import pytest
import serial

from sim_harness.twins.pty_twin import PtyTwin


class Recorder(PtyTwin):
    def __init__(self, threaded: bool):
        super().__init__("recorder")
        self.received = bytearray()
        if threaded:
            self.start()

    def on_bytes(self, data: bytes) -> None:
        self.received += data


@pytest.mark.parametrize("threaded", [False, True])
def test_sync_returns_after_every_written_byte_is_processed(threaded):
    with Recorder(threaded) as twin:
        port = serial.Serial(twin.port_path, baudrate=115200, timeout=0.1)
        expected = bytearray()
        for i in range(2000):  # many small writes, each checked at once: no lag between write and sync
            chunk = bytes((i % 256, (i * 7) % 256, 0x80 | i % 128))
            port.write(chunk)
            expected += chunk
            twin.sync()
            assert twin.received == expected
        port.close()


def test_port_is_raw_no_echo_no_newline_translation():
    with Recorder(threaded=False) as twin:
        fd = os.open(twin.port_path, os.O_RDWR | os.O_NOCTTY)
        os.write(fd, b"\r\n\x03\x04\x11\x13\xff")
        twin.sync()
        assert bytes(twin.received) == b"\r\n\x03\x04\x11\x13\xff"
        twin.send(b"\r\n\x00")
        assert os.read(fd, 16) == b"\r\n\x00"
        os.close(fd)


def test_driver_can_close_and_reopen_the_port():
    with Recorder(threaded=True) as twin:
        for _ in range(3):
            port = serial.Serial(twin.port_path, timeout=0.1)
            port.write(b"ab")
            port.close()
        twin.sync()
        assert bytes(twin.received) == b"ababab"


def test_unplug_makes_driver_io_fail():
    twin = Recorder(threaded=True)
    port = serial.Serial(twin.port_path, timeout=0.1)
    twin.unplug()
    with pytest.raises((serial.SerialException, OSError)):
        port.write(b"x")
        port.read(1)
    port.close()


def test_wire_baud_reports_what_the_driver_set():
    with Recorder(threaded=False) as twin:
        port = serial.Serial(twin.port_path, baudrate=1_000_000)
        assert twin.wire_baud() == 1_000_000
        port.baudrate = 57600
        assert twin.wire_baud() == 57600
        port.close()


def test_a_thread_asleep_in_select_stops_when_asked():
    """twins/thread_stop.ThreadStop (the twins' and the HIL proxy's): the pipe wakes a select() that would
    otherwise sleep a minute; asking from the thread itself does not wait for it."""
    import select
    import threading

    from sim_harness.twins.thread_stop import ThreadStop

    stop = ThreadStop()
    woke, selecting = [], threading.Event()

    def worker() -> None:
        while not stop.requested():
            selecting.set()
            ready, _, _ = select.select([stop.fd], [], [], 60.0)
            woke.append(bool(ready))
        stop.stop(threading.current_thread())  # from inside: returns at once

    thread = threading.Thread(target=worker, daemon=True)
    thread.start()
    assert selecting.wait(30.0)
    stop.stop(thread, timeout_s=30.0)
    assert not thread.is_alive() and woke == [True]
    stop.close()
    stop.close()  # idempotent
    stop.request()  # after close: nothing to wake, no error
