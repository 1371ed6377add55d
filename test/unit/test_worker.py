"""The shared background worker (particle_sim/transport/worker.py) and the two policies its
users give it: the curve loader's newest ``set`` and the viewer layers' capped queue.

A gate (an Event the first job waits on) holds the worker busy, so what queues meanwhile is
known exactly; every wait has a timeout, so a broken worker fails instead of hanging.
"""

import threading

import pytest

from curve_animator import curve_file, loading
from particle_sim.transport.worker import Worker
from particle_sim.viewer import layers

WAIT = 5.0  # [s] at most for anything the worker should do at once


class Recorder:
    """``work`` for a Worker: records each call's jobs; a job 'gate' waits for ``opened``."""

    def __init__(self, fail=()):
        self.calls = []
        self.started = threading.Event()
        self.opened = threading.Event()
        self.fail = set(fail)
        self.threads = set()

    def __call__(self, jobs):
        self.threads.add(threading.current_thread().name)
        self.calls.append(list(jobs))
        if 'gate' in jobs:
            self.started.set()
            assert self.opened.wait(WAIT)
        bad = self.fail.intersection(jobs)
        if bad:
            raise RuntimeError(f'job {sorted(bad)[0]} failed')

    def jobs(self):
        return [j for call in self.calls for j in call]


def busy_worker(work, **kw):
    """A worker that has started the job 'gate' and waits in it."""
    w = Worker(work, 'test-worker', **kw)
    w.submit('gate')
    assert work.started.wait(WAIT)
    return w


def test_jobs_run_one_at_a_time_in_submit_order_off_the_calling_thread():
    work = Recorder()
    w = busy_worker(work)
    for job in 'abc':
        assert w.submit(job) == []
    assert w.pending()
    work.opened.set()
    assert w.wait_idle(WAIT)
    assert work.calls == [['gate'], ['a'], ['b'], ['c']]
    assert work.threads == {'test-worker'} and not w.pending()
    assert w.stop()


def test_batch_none_hands_over_everything_queued_at_once():
    work = Recorder()
    w = busy_worker(work, batch=None)
    for job in 'abc':
        w.submit(job)
    work.opened.set()
    assert w.wait_idle(WAIT)
    assert work.calls == [['gate'], ['a', 'b', 'c']]
    w.stop()


def test_the_policy_decides_what_queues_and_submit_returns_what_it_dropped():
    def newest_only(queue, job):
        dropped = list(queue)
        queue.clear()
        queue.append(job)
        return dropped

    work = Recorder()
    w = busy_worker(work, admit=newest_only)
    assert w.submit('a') == []
    assert w.submit('b') == ['a']
    assert w.submit('c') == ['b']
    work.opened.set()
    assert w.wait_idle(WAIT)
    assert work.jobs() == ['gate', 'c']
    w.stop()


def test_a_failing_job_is_reported_and_the_worker_goes_on():
    errors = []
    work = Recorder(fail={'bad'})
    w = Worker(work, 'test-worker', on_error=lambda jobs, e: errors.append((list(jobs), str(e))))
    for job in ('a', 'bad', 'c'):
        w.submit(job)
    assert w.wait_idle(WAIT)
    assert work.jobs() == ['a', 'bad', 'c']
    assert errors == [(['bad'], 'job bad failed')]
    # A reporter that fails itself does not end the worker either.
    w2 = Worker(Recorder(fail={'bad'}), 'test-worker', on_error=lambda jobs, e: 1 / 0)
    w2.submit('bad')
    w2.submit('ok')
    assert w2.wait_idle(WAIT) and w2._work.jobs() == ['bad', 'ok']
    w.stop(), w2.stop()


def test_stop_while_busy_lets_the_job_finish_and_drops_the_rest():
    work = Recorder()
    w = busy_worker(work)
    w.submit('queued')
    assert not w.wait_idle(0.05)  # busy: not idle
    assert w.stop(timeout=0.05) is False  # the gate still runs
    assert w.submit('late') == ['late']  # nothing queues after stop
    work.opened.set()
    assert w.stop(timeout=WAIT) is True
    assert work.jobs() == ['gate'] and not w.pending()  # 'queued' never runs
    assert not w._thread.is_alive()


def test_stop_before_any_job_and_a_bad_batch():
    w = Worker(Recorder(), 'never-started')
    assert w.stop() and w.wait_idle(0) and not w.pending()
    with pytest.raises(ValueError, match='batch'):
        Worker(Recorder(), 'x', batch=0)


# --- the users' policies ---------------------------------------------------------------------
def test_the_layers_queue_keeps_at_most_max_pending_and_drops_the_oldest():
    work = Recorder()
    w = busy_worker(work, admit=layers.capped, batch=None)
    msgs = [('scene', f't{i}', b'') for i in range(layers.MAX_PENDING + 2)]
    dropped = [d for m in msgs for d in w.submit(m)]
    assert dropped == msgs[:2]
    work.opened.set()
    assert w.wait_idle(WAIT)
    assert work.calls[1] == msgs[2:]
    w.stop()


def test_the_loader_keeps_only_the_newest_set_and_every_poll():
    gate, started, loaded = threading.Event(), threading.Event(), []
    notified = threading.Semaphore(0)

    def load_fn(path):
        loaded.append(path)
        if path == 'first':
            started.set()
            assert gate.wait(WAIT)
        if path == 'broken':
            raise OSError('disk on fire')
        return path

    ld = loading.Loader(notified.release, load_fn)
    t1 = ld.submit('set', 'first', 'v1')
    assert started.wait(WAIT)
    ld.submit('set', 'second')
    ld.submit('poll', 'polled', key=(1, 2, 3))
    ld.submit('set', 'broken', 'v4')  # supersedes 'second', not the poll
    assert ld.latest == t1 + 3 and ld.pending()
    gate.set()
    for _ in range(3):
        assert notified.acquire(timeout=WAIT)
    assert loaded == ['first', 'polled', 'broken']
    done = ld.take()
    assert [(j.token, j.kind, j.path) for j in done] == [
        (t1, 'set', 'first'), (t1 + 2, 'poll', 'polled'), (t1 + 3, 'set', 'broken')]
    assert done[0].result == 'first' and done[0].value == 'v1' and done[1].key == (1, 2, 3)
    assert isinstance(done[2].error, curve_file.CurveFileError)
    assert 'disk on fire' in str(done[2].error) and done[2].result is None
    assert ld.take() == []
    ld.stop()
