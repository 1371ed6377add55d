"""Foreign strings cut short before they are logged; counts that survive the throttle."""

from particle_sim.viewer.feed import Feed
from particle_sim.wire.markers import encode_segments
from particle_sim.wire.reports import MAX_LOGGED, Failures, Rejections, shorten


def test_shorten_cuts_and_escapes():
    assert shorten('map') == 'map'
    long = shorten('x' * 1_000_000)
    assert long == 'x' * MAX_LOGGED + '... (1000000 characters)'
    forged = shorten('a\n[ERROR] [simulator]: forged line\x1b[31m')
    assert '\n' not in forged and '\x1b' not in forged and '\\n' in forged
    assert shorten(b'bytes') == "b'bytes'"


def test_rejections_state_the_count_and_failures_log_once():
    now = [0.0]
    logs = []
    r = Rejections(logs.append, period=5.0, clock=lambda: now[0])
    for _ in range(4):
        r.reject('t', 'bad')
    now[0] = 6.0
    r.reject('t', 'bad')
    assert logs == ['t: bad [1 refused on t since start, 1 since the last warning]',
                    't: bad [5 refused on t since start, 4 since the last warning]']
    assert r.counts() == {'t': 5} and r.total == 5
    errors, infos = [], []
    f = Failures(errors.append, infos.append)
    for _ in range(3):
        f.failed('step', 'boom')
    f.ok('step')
    f.ok('step')
    assert len(errors) == 1 and infos == ['step works again after 3 failures']
    assert f.total == 3 and f.take_window() == 3 and f.take_window() == 0


def test_a_huge_frame_id_in_a_segments_frame_is_logged_cut_short():
    import numpy as np

    logs = []
    feed = Feed(['s'], warn=logs.append, info=logs.append, threaded_layers=False)
    buf = encode_segments(np.zeros((1, 2, 3)), np.ones((1, 2, 4), np.float32),
                          frame_id='q' * 1_000_000)
    feed.on_segments('s', buf)
    assert logs and all(len(line) < 400 for line in logs), [len(x) for x in logs]
    assert feed.rejections.counts() == {'s': 1}
