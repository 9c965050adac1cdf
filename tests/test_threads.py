"""BackgroundCall: the value or the error of a call run on a daemon thread of its own."""

import threading

import pytest

from showme.threads import BackgroundCall


def test_result_is_the_value_computed_on_another_thread():
    started = threading.Event()
    release = threading.Event()

    def work(a, b):
        started.set()
        release.wait(5)  # the caller goes on while the call waits
        return a + b, threading.current_thread()

    call = BackgroundCall(work, 2, 3, name="probe")
    assert started.wait(5)
    assert not call.done()
    release.set()
    value, thread = call.result()
    assert value == 5
    assert thread is not threading.main_thread() and thread.name == "probe" and thread.daemon
    assert call.done()


def test_result_raises_the_calls_error():
    def fail():
        raise ValueError("no hand in frame 7")

    call = BackgroundCall(fail)
    with pytest.raises(ValueError, match="frame 7"):
        call.result()
