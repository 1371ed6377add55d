"""The curve file format: what parses, every error and its `path:line:`, and a fuzz test."""

import os

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import REPO
from curve_animator import bezier, curve_file
from curve_animator.curve_file import CurveFileError
from particle_sim.core.sim_params import spheres
from particle_sim.transport.dds import config_path

SEVEN = '0 0 0 1 1 1 1\n1 0 0 1 2 1 2\n1 1 0 2 2 1 3\n'


def write(tmp_path, text, name='c.txt'):
    p = tmp_path / name
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(p)


def error(tmp_path, text):
    path = write(tmp_path, text)
    with pytest.raises(CurveFileError) as e:
        curve_file.load(path)
    assert str(e.value).startswith(path + ':')
    return e.value


def test_default_seven_columns(tmp_path):
    c = curve_file.load(write(tmp_path, SEVEN))
    assert c.columns == curve_file.DEFAULT_COLUMNS
    assert c.values.shape == (3, 7)
    ch = c.channels()
    assert list(ch) == ['emitter', 'attractor', 'mass']
    np.testing.assert_array_equal(ch['emitter'][1], [1, 0, 0])
    np.testing.assert_array_equal(ch['attractor'][2], [2, 2, 1])
    np.testing.assert_array_equal(ch['mass'][:, 0], [1, 2, 3])


def test_commas_comments_blank_lines_and_crlf(tmp_path):
    text = ('# a comment\r\n\r\n'
            '0, 0, 0, 1, 1, 1, 1.5   # trailing comment\r\n'
            '  1,0 0\t1 , 2 1 2e0\r\n'
            '\n'
            '+1 1. .0 2 2 1 -3e-1\n').replace('-3e-1', '3e-1')
    c = curve_file.load(write(tmp_path, text))
    np.testing.assert_allclose(c.values[:, 6], [1.5, 2.0, 0.3])
    np.testing.assert_allclose(c.values[2, :3], [1.0, 1.0, 0.0])


def test_header_subset_in_any_order(tmp_path):
    text = '# columns: mass, emitter.z emitter.x emitter.y\n2 3 1 2\n1 6 4 5\n4 9 7 8\n'
    c = curve_file.load(write(tmp_path, text))
    assert c.columns == ('mass', 'emitter.z', 'emitter.x', 'emitter.y')
    ch = c.channels()
    assert list(ch) == ['emitter', 'mass']
    np.testing.assert_array_equal(ch['emitter'], [[1, 2, 3], [4, 5, 6], [7, 8, 9]])
    np.testing.assert_array_equal(ch['mass'][:, 0], [2, 1, 4])


def test_extra_ejection_channel(tmp_path):
    text = '# Columns: EJECTION.x ejection.y ejection.z\n0 0 1\n1 0 -1\n0 1 2\n'
    ch = curve_file.load(write(tmp_path, text)).channels()
    assert list(ch) == ['ejection']
    np.testing.assert_array_equal(ch['ejection'][1], [1, 0, -1])


def test_bom_and_utf8_comment_are_text(tmp_path):
    text = '\ufeff# m\u00b2 \u2014 a comment\n' + SEVEN
    assert curve_file.load(write(tmp_path, text)).values.shape == (3, 7)


@pytest.mark.parametrize('text, line, words', [
    ('', 0, 'file is empty'),
    ('\n  \n', 0, 'file is empty'),
    ('# only a comment\n', 0, 'no sets of values'),
    ('0 0 0 1 1 1 1\n\n1 0 0 1 2 1 2\n', 3, 'only 2 sets'),
    (SEVEN + '1 2 3 4 5 6\n', 4, 'expected 7 values, got 6'),
    ('1 2 3 4 5 6 7 8\n' + SEVEN, 1, 'expected 7 values, got 8'),
    (SEVEN.replace('1 2 1 2', '1 2 x 2'), 2, "attractor.z: 'x' is not a number"),
    (SEVEN.replace('1 2 1 2', '1 2 1_0 2'), 2, "'1_0' is not a number"),
    (SEVEN.replace('1 2 1 2', '1 2 0x10 2'), 2, 'is not a number'),
    (SEVEN.replace('1 2 1 2', '1,,2 1 2'), 2, 'empty value'),
    (SEVEN.replace('1 2 1 2', '1 2 1 2,'), 2, 'empty value'),
    (SEVEN.replace('2 2 1 3', 'nan 2 1 3'), 3, "attractor.x is 'nan': NaN and inf"),
    (SEVEN.replace('2 2 1 3', '2 2 -Inf 3'), 3, 'NaN and inf'),
    (SEVEN.replace('2 2 1 3', '2 2 1e999 3'), 3, 'too large to be finite'),
    (SEVEN.replace('1 2 1 2', '1 2 1 0'), 2, 'mass must be > 0, got 0'),
    (SEVEN.replace('1 2 1 2', '1 2 1 -0.5'), 2, 'mass must be > 0'),
    ('# columns: emitter.x emitter.y emitter.w\n', 1, "unknown column name 'emitter.w'"),
    ('# columns: mass mass\n', 1, "'mass' appears twice"),
    ('# columns: mass emitter.x\n1 2\n', 1, 'missing emitter.y, emitter.z'),
    ('# columns:\n', 1, 'names no columns'),
    ('\n# columns: mass\n# columns: mass\n', 3, 'twice (first on line 2)'),
    (SEVEN + '# columns: mass\n', 4, 'after the first row'),
    ('# columns: mass\n1\n2\n-3\n', 4, 'mass must be > 0'),
    (b'0 0 0 1 1 1 1\n1 0 \xff 0 1 2 1 2\n', 2, 'byte 0xff is not text'),
    (b'\n\n0 0 0 1 1 1\x00 1\n', 3, 'character 0x00 is not text'),
    (b'0 0 0 1 1 1 1\x0c\n', 1, 'character 0x0c is not text'),
])
def test_each_error_names_path_line_and_problem(tmp_path, text, line, words):
    e = error(tmp_path, text)
    assert e.line == line
    assert str(e).startswith(f'{e.path}:{line}: ')
    assert words in str(e)


def test_missing_file(tmp_path):
    path = str(tmp_path / 'nope.txt')
    with pytest.raises(CurveFileError, match=f'^{path}:0: cannot read file: No such file'):
        curve_file.load(path)


def test_directory_is_unreadable(tmp_path):
    with pytest.raises(CurveFileError, match=':0: not a regular file: a directory'):
        curve_file.load(str(tmp_path))


def test_fifo_and_devices_are_refused_without_blocking(tmp_path):
    """A FIFO with no writer would block open(), one with a silent writer read(): both are
    refused at once, as is a device that never ends."""
    import threading
    import time

    fifo = tmp_path / 'curve.fifo'
    os.mkfifo(fifo)
    writer = os.open(fifo, os.O_RDWR)  # a writer that never writes: read() would wait forever
    try:
        for path, kind in ((fifo, 'a FIFO'), ('/dev/zero', 'a character device')):
            result = []
            t = threading.Thread(target=lambda p=path, r=result: r.append(_error(p)), daemon=True)
            t0 = time.monotonic()
            t.start()
            t.join(5.0)
            assert result, f'load({path}) blocked'
            assert time.monotonic() - t0 < 1.0
            assert result[0].endswith(f':0: not a regular file: {kind}'), result
    finally:
        os.close(writer)


def _error(path):
    try:
        curve_file.load(str(path))
    except CurveFileError as e:
        return str(e)
    return 'loaded'


def test_at_most_ten_thousand_sets(tmp_path):
    row = '1 2 3 4 5 6 1\n'
    assert curve_file.load(write(tmp_path, row * curve_file.MAX_SETS)).values.shape == \
        (curve_file.MAX_SETS, 7)
    path = write(tmp_path, '# header comment\n' + row * (curve_file.MAX_SETS + 1))
    with pytest.raises(CurveFileError, match=rf':{curve_file.MAX_SETS + 2}: more than 10000 sets'):
        curve_file.load(path)


@pytest.mark.parametrize('column, bad, good', [(0, '1.7e308', '1e9'), (4, '-2e9', '-1e9'),
                                                 (6, '1e7', '1e6')])
def test_values_are_bounded_so_the_curve_stays_finite(tmp_path, column, bad, good):
    rows = [['1', '2', '3', '4', '5', '6', '1'] for _ in range(3)]
    rows[1][column] = good
    values = curve_file.load(write(tmp_path, '\n'.join(' '.join(r) for r in rows))).values
    assert np.isfinite(bezier.coefficients(values)).all()
    rows[1][column] = bad
    with pytest.raises(CurveFileError, match=rf':2: {curve_file.DEFAULT_COLUMNS[column]} is '
                       rf'{bad}: outside \+-'):
        curve_file.load(write(tmp_path, '\n'.join(' '.join(r) for r in rows)))


@pytest.mark.skipif(os.geteuid() == 0, reason='root reads any file')
def test_unreadable_file(tmp_path):
    path = write(tmp_path, SEVEN)
    os.chmod(path, 0)
    with pytest.raises(CurveFileError, match=':0: cannot read file: Permission denied'):
        curve_file.load(path)


def test_over_ten_megabytes(tmp_path):
    path = tmp_path / 'big.txt'
    with open(path, 'wb') as f:
        f.write(SEVEN.encode())
        f.truncate(curve_file.MAX_BYTES + 1)  # sparse: no 10 MB written
    with pytest.raises(CurveFileError, match=r':0: file is 10485761 bytes, over the 10 MB'):
        curve_file.load(path)


def test_exactly_ten_megabytes_is_allowed(tmp_path):
    data = SEVEN.encode() + b'#' * (curve_file.MAX_BYTES - len(SEVEN) - 1) + b'\n'
    assert len(data) == curve_file.MAX_BYTES
    assert curve_file.load(write(tmp_path, data)).values.shape == (3, 7)


def test_every_shipped_sample_parses_and_keeps_mass_positive():
    folder = config_path('curves')
    names = sorted(os.listdir(folder))
    assert 'lively.txt' in names and len(names) >= 2
    for name in names:
        c = curve_file.load(os.path.join(folder, name))
        for ch, values in c.channels().items():
            line = bezier.sample(bezier.coefficients(values), per_segment=64)
            if ch == 'mass':
                assert line.min() > 0.0, name


def test_lively_sample_is_lively():
    c = curve_file.load(config_path('curves', 'lively.txt'))
    assert c.columns == curve_file.DEFAULT_COLUMNS
    assert len(c.values) >= 6
    assert np.all(np.ptp(c.values, axis=0) > 0.2), 'every value varies'
    mass = c.channels()['mass'][:, 0]
    assert mass.max() / mass.min() >= 3.0, 'mass varies several-fold'


def test_lively_emitter_weaves_past_the_obstacles():
    with open(os.path.join(REPO, 'config', 'params.yaml')) as f:
        sim = yaml.safe_load(f)['/**/simulator']['ros__parameters']
    centers, radii = spheres(sim['obstacles'])
    ch = curve_file.load(config_path('curves', 'lively.txt')).channels()
    for name in ('emitter', 'attractor'):
        line = bezier.sample(bezier.coefficients(ch[name]), per_segment=200)
        gap = np.linalg.norm(line[:, None] - centers[None], axis=2) - radii  # (s, obstacles)
        assert gap.min() > 0.2, f'{name} comes within 0.2 m of an obstacle'
        if name == 'emitter':
            assert np.sum(gap.min(axis=0) < 1.0) >= 3, 'the emitter passes close to 3 spheres'
    mass = bezier.sample(bezier.coefficients(ch['mass']), per_segment=200)
    assert mass.max() / mass.min() >= 3.0


def test_a_sample_uses_the_header_with_a_subset():
    folder = config_path('curves')
    subsets = [curve_file.load(os.path.join(folder, n)).columns for n in os.listdir(folder)]
    assert any(len(cols) < 7 for cols in subsets)


# --- fuzz: nothing but CurveFileError, whatever the bytes -------------------------------------

TOKENS = ['0', '1.5', '-2', '1e3', 'nan', 'inf', 'x', ',', ' ', '\t', '#', '# columns:',
          'mass', 'emitter.x', 'emitter.y', 'emitter.z', 'attractor.x', '1e999', '\x00',
          '\xe9', '.', '+', 'e', '\r']
lines = st.lists(st.sampled_from(TOKENS), max_size=12).map(''.join)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=400))
def test_fuzz_random_bytes(data):
    try:
        c = curve_file.parse(data, 'fuzz')
    except CurveFileError as e:
        assert str(e).startswith('fuzz:')
    else:
        assert c.values.shape[0] >= 3 and np.all(np.isfinite(c.values))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(lines, max_size=8), st.sampled_from(['', '# columns: mass\n',
                                                    '# columns: mass emitter.x\n']))
def test_fuzz_random_lines(body, header):
    data = (header + '\n'.join(body)).encode('utf-8')
    try:
        c = curve_file.parse(data, 'fuzz')
    except CurveFileError as e:
        assert str(e).startswith('fuzz:')
    else:
        assert c.values.shape == (len(c.values), len(c.columns))
        assert np.all(np.isfinite(c.values))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(st.floats(0.01, 1e6), min_size=7, max_size=7), min_size=3,
                max_size=10),
       st.sampled_from([' ', ',', ', ', '\t']))
def test_fuzz_valid_rows_round_trip(rows, sep):
    data = '\n'.join(sep.join(repr(x) for x in row) for row in rows).encode()
    c = curve_file.parse(data, 'ok')
    np.testing.assert_array_equal(c.values, np.array(rows))
