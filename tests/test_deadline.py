"""base.deadline: a whole blocking call bounded by SIGALRM, with a timer armed outside it (here
the test's own; in the suite pytest-timeout's) kept to its handler and its time."""

import signal
import threading
import time

import pytest

from stackguide.base.deadline import deadline

pytestmark = pytest.mark.timeout(0)  # the tests arm the only timer themselves


class Late(Exception):
    pass


@pytest.fixture()
def outer():
    """An outer timer whose handler records when it rang, and nothing else."""
    rang: list[float] = []
    old = signal.signal(signal.SIGALRM, lambda *_: rang.append(time.monotonic()))
    yield rang
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, old)


def test_a_call_past_its_deadline_raises_and_an_outer_timer_rings_at_its_own_time(outer):
    start = time.monotonic()
    signal.setitimer(signal.ITIMER_REAL, 0.6)
    with pytest.raises(Late), deadline(0.2, Late):
        time.sleep(5)
    assert 0.2 <= time.monotonic() - start < 0.4
    assert not outer
    time.sleep(0.6)
    assert len(outer) == 1 and 0.55 <= outer[0] - start < 0.8


def test_an_outer_timer_due_first_rings_first_and_the_deadline_still_holds(outer):
    start = time.monotonic()
    signal.setitimer(signal.ITIMER_REAL, 0.2)
    with pytest.raises(Late), deadline(0.5, Late):
        time.sleep(5)
    assert 0.5 <= time.monotonic() - start < 0.7
    assert len(outer) == 1 and 0.15 <= outer[0] - start < 0.35


def test_a_call_inside_its_deadline_leaves_no_timer_and_the_old_handler():
    old = signal.getsignal(signal.SIGALRM)
    with deadline(5, Late):
        time.sleep(0.05)
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
    assert signal.getsignal(signal.SIGALRM) is old


def test_outside_the_main_thread_the_call_runs_unbounded():
    done = []

    def work():
        with deadline(0.05, Late):
            time.sleep(0.2)
        done.append(True)

    thread = threading.Thread(target=work)
    thread.start()
    thread.join()
    assert done == [True]
