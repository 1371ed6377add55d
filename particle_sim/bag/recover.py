"""``recorder --recover``: make a damaged or unfinished bag readable, never destroying anything.

What it promises (docs/bag.md):

* **Nothing is overwritten, shrunk or deleted.** The result is written to a new file in the bag
  directory and read back; only then is the original storage file renamed to
  ``<name>.orig`` (bytes unchanged; an sqlite3 ``-journal`` goes along as ``<name>.orig-journal``)
  and the result takes its name. An old ``metadata.yaml`` is kept as ``metadata.yaml.orig``.
* **A bag is complete only once it was read back**: the new file through the checked reader
  (summary CRC, every chunk's CRC, every message counted) and through rosbags' ``Reader``.
* **Every readable message is kept, no damaged one is**: MCAP is scanned record by record with
  every length bounded by the file. A chunk is kept only when its CRC-32 matches (chunks whose
  writer stored no CRC: when every record in it parses). After a damaged region the scan finds
  the next intact record from the summary's chunk index (when the summary survived) or by
  resynchronising on record boundaries, accepting a chunk there only when its CRC matches. The
  report names the first bad CRC and every skipped region with file offsets.
* sqlite3: the database is read from a copy when it has a hot ``-journal`` or ``-wal`` (rolling
  back a copy, not the original; read-only files work too); a rolled-back copy becomes the bag's
  database, and ``metadata.yaml`` is rebuilt from the committed rows.

No ROS imports here.
"""

import os
import re
import shutil
import sqlite3
import struct
import tempfile
import zlib
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path

from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from ruamel.yaml import YAML

from particle_sim.bag import mcap as m
from particle_sim.bag.mcap_read import (
    BagError,
    ChunkRef,
    Corrupt,
    CorruptChunk,
    McapFile,
    Source,
    chunk_head,
    load_chunk,
    parse_channel,
    parse_schema,
    read_summary,
    record_head,
)
from particle_sim.bag.types import TypeRefused, split_type_name
from particle_sim.transport.files import FileProblem, read_regular, regular_size

__all__ = ['BagError', 'recover', 'scan_mcap', 'check_bag', 'metadata_dict']

KNOWN_OPS = {m.OP_HEADER, m.OP_SCHEMA, m.OP_CHANNEL, m.OP_MESSAGE, m.OP_CHUNK,
             m.OP_MESSAGE_INDEX, m.OP_METADATA, 0x09, 0x0A, m.OP_DATA_END}
MAX_METADATA_BYTES = 16 << 20  # a metadata.yaml is a few kB; rosbags would read any size whole
_WINDOW = 16 << 20  # resync searches this much of the file at a time
_CANDIDATE = re.compile(rb'[\x03\x04\x06]')  # records worth resyncing on: schema, channel, chunk


@dataclass
class Chunk(ChunkRef):
    """A chunk that passed every check, with the message index it needs."""

    index: dict = field(default_factory=dict)  # channel id -> [(log_time, record offset)]
    found_by: str = 'scan'                      # scan | summary | resync


@dataclass
class Salvage:
    """What a scan of one MCAP file found. Times in ns since the epoch."""

    size: int = 0
    schemas: dict = field(default_factory=dict)     # id -> Schema
    channels: dict = field(default_factory=dict)    # id -> Channel
    chunks: list = field(default_factory=list)      # Chunk, in file order
    loose: list = field(default_factory=list)       # (log_time, cid, record bytes) outside chunks
    bad: list = field(default_factory=list)         # (start, end, reason) skipped regions
    first_bad_crc: str = ''
    tail: str = ''              # how the file ended, when it was not closed
    data_end: bool = False      # a DataEnd record closed the data section
    summary_ok: bool = False
    summary_error: str = ''
    summary_chunks: int = 0
    summary_count: int = None
    unchecked: int = 0          # chunks kept without a stored CRC

    @property
    def counts(self):
        out = {}
        for c in self.chunks:
            for cid, entries in c.index.items():
                out[cid] = out.get(cid, 0) + len(entries)
        for _t, cid, _r in self.loose:
            out[cid] = out.get(cid, 0) + 1
        return out

    @property
    def message_count(self):
        return sum(self.counts.values())

    @property
    def intact(self):
        """Closed properly, nothing damaged: the file needs no rewrite."""
        return (self.data_end and self.summary_ok and not self.bad and not self.loose
                and self.summary_chunks == len(self.chunks)
                and self.summary_count in (None, self.message_count))

    def times(self):
        ts = [t for c in self.chunks for e in c.index.values() for t, _ in e]
        ts += [t for t, _c, _r in self.loose]
        return (min(ts), max(ts)) if ts else (0, 0)


def _plausible_schema(sch):
    try:
        split_type_name(sch.name)
    except TypeRefused:
        return False
    return sch.encoding in ('ros2msg', 'ros2idl', 'omgidl', '')


def _plausible_channel(ch):
    return ch.topic.startswith('/') and ch.encoding == 'cdr' and ch.id > 0


def _verified_chunk(src, at, limit, found_by, length=None):
    """The chunk record at ``at`` as a :class:`Chunk` after every check, else CorruptChunk.
    ``length``: the record length a chunk index gives (see :func:`chunk_head`)."""
    ref = chunk_head(src, at, limit, length)
    index = {}
    for msg in load_chunk(src, ref):
        index.setdefault(msg.channel, []).append((msg.log_time, msg.at))
    return Chunk(**vars(ref), index=index, found_by=found_by), ref.crc


def _record_at(src, at, limit, s, strict):
    """Check the record at ``at`` and take what it holds into ``s``; return its end.

    ``strict`` (after damage): only a chunk with a matching CRC, or a schema or channel record
    that parses exactly into plausible values, counts as found.
    """
    op, length = record_head(src, at, limit)
    end = at + 9 + length
    if op not in KNOWN_OPS:
        raise Corrupt(src.path, at, f'unknown record opcode 0x{op:02x}')
    if strict and op not in (m.OP_CHUNK, m.OP_SCHEMA, m.OP_CHANNEL):
        raise Corrupt(src.path, at, 'not a record to resync on')
    if op == m.OP_CHUNK:
        chunk, crc = _verified_chunk(src, at, limit, 'resync' if strict else 'scan')
        if strict and not crc:
            raise Corrupt(src.path, at, 'a chunk without CRC cannot be trusted after damage')
        s.chunks.append(chunk)
        if not crc:
            s.unchecked += 1
    elif op in (m.OP_SCHEMA, m.OP_CHANNEL):
        body = src.read(at + 9, length, limit=limit)
        if op == m.OP_SCHEMA:
            rec = parse_schema(body, at + 9, src.path)
            if strict and not _plausible_schema(rec):
                raise Corrupt(src.path, at, 'implausible schema record')
            s.schemas.setdefault(rec.id, rec)
        else:
            rec = parse_channel(body, at + 9, src.path)
            if strict and not _plausible_channel(rec):
                raise Corrupt(src.path, at, 'implausible channel record')
            s.channels.setdefault(rec.id, rec)
    elif op == m.OP_MESSAGE:
        if length < 22:
            raise Corrupt(src.path, at, f'message record of {length} bytes')
        cid, _seq, log_time = struct.unpack('<HIQ', src.read(at + 9, 14))
        s.loose.append((log_time, cid, src.read(at, 9 + length)))
    elif op == m.OP_DATA_END:
        s.data_end = True
    return end


def _search(src, start, stop, limit, s):
    """Byte-wise search of ``[start, stop)`` for a record that passes the strict checks."""
    pos = start
    while pos < stop:
        buf = src.read(pos, min(_WINDOW, stop - pos) + 8 if stop < limit else
                       min(_WINDOW, stop - pos))
        for hit in _CANDIDATE.finditer(buf, 0, min(len(buf), stop - pos)):
            off, i = pos + hit.start(), hit.start()
            if i + 9 <= len(buf):  # cheap pre-check on the bytes at hand
                (length,) = struct.unpack_from('<Q', buf, i + 1)
                if length > limit - off - 9:
                    continue
            try:
                return off, _record_at(src, off, limit, s, strict=True)
            except Corrupt:
                continue
        pos += min(_WINDOW, stop - pos)
    return None


def _indexed_chunk(src, ref, limit, s):
    """The chunk a summary's chunk index ``ref`` points at, if its CRC matches (its own record
    head may be damaged: the index's length is used); else Corrupt."""
    chunk, crc = _verified_chunk(src, ref.offset, limit, 'summary', ref.length)
    if not crc:
        raise Corrupt(src.path, ref.offset, 'a chunk without CRC cannot be trusted after damage')
    s.chunks.append(chunk)
    return chunk.offset + chunk.length


def _resync(src, start, limit, s, summary_refs):
    """The first offset from ``start`` on where an intact record begins (taken into ``s``), and
    that record's end; (limit, limit) when there is none. Between the chunks the summary
    indexes the bytes are searched too, so schema and channel records there are found."""
    nexts = [r for r in summary_refs if r.offset >= start]
    for ref in nexts + [None]:
        stop = limit if ref is None else ref.offset
        found = _search(src, start, stop, limit, s)
        if found:
            return found
        if ref is None:
            break
        try:
            return stop, _indexed_chunk(src, ref, limit, s)
        except Corrupt:
            start = stop + 1
    return limit, limit


def scan_mcap(path):
    """Scan ``path`` record by record, keeping every intact record; see the module doc."""
    src = Source(path)
    try:
        return _scan(src)
    finally:
        src.close()


def _scan(src):
    s = Salvage(size=src.size)
    head = src.read(0, min(8, src.size), 'magic')
    summary = None
    try:
        summary = read_summary(src)
        s.summary_ok = True
        s.summary_chunks = len(summary.chunks)
        s.summary_count = summary.message_count
    except BagError as e:
        s.summary_error = str(e)
    refs = sorted(summary.chunks, key=lambda c: c.offset) if summary else []
    limit = summary.data_end if summary else src.size
    at = 8
    if head != m.MAGIC:
        s.bad.append((0, 8, 'bad magic bytes'))
    while at < limit and not s.data_end:
        try:
            at = _record_at(src, at, limit, s, strict=False)
            continue
        except Corrupt as e:
            err = e
        resume, end = _resync(src, at + 1, limit, s, refs)
        if resume >= limit and err.past_end:
            # A record cut off by the end of the file, nothing intact after it: what a killed
            # recorder leaves behind.
            s.tail = f'the file ends inside a record at byte {at} ({limit - at} bytes)'
            break
        if isinstance(err, CorruptChunk) and 'CRC mismatch' in err.what and not s.first_bad_crc:
            s.first_bad_crc = str(err)
        s.bad.append((at, resume, str(err)))
        at = end
    if summary is not None:
        # Chunks the scan did not reach, e.g. behind a region it could not resync over.
        have = {c.offset for c in s.chunks}
        for ref in refs:
            if ref.offset not in have:
                try:
                    _indexed_chunk(src, ref, limit, s)
                except Corrupt:
                    pass
        for sid, sch in summary.schemas.items():
            s.schemas.setdefault(sid, sch)
        for cid, ch in summary.channels.items():
            s.channels.setdefault(cid, ch)
    s.chunks.sort(key=lambda c: c.offset)
    if not s.chunks and not s.loose and not s.channels and head != m.MAGIC:
        raise BagError(f'{src.path} is not an MCAP file (bad magic bytes, and no intact '
                       'MCAP record in it)')
    return s


# -- writing the recovered file ----------------------------------------------------------------
class _Out:
    """The new MCAP file: records appended, offsets tracked, chunk bytes copied in-kernel."""

    def __init__(self, path):
        self.f = open(path, 'xb')
        self.offset = 0

    def write(self, data):
        self.f.write(data)
        self.offset += len(data)

    def copy(self, src, at, n):
        self.f.flush()
        left = n
        while left:
            try:
                k = os.copy_file_range(src.fd, self.f.fileno(), left, at + n - left)
            except OSError:
                k = 0
            if k <= 0:  # not supported here: plain reads
                piece = src.read(at + n - left, min(left, 16 << 20))
                self.f.write(piece)
                self.f.flush()
                k = len(piece)
            left -= k
        self.f.seek(0, os.SEEK_END)
        self.offset += n


def _write_indexes(out, index):
    offsets, at = {}, out.offset
    for cid in sorted(index):
        rec = m.message_index_record(cid, index[cid])
        offsets[cid] = at
        out.write(rec)
        at += len(rec)
    return offsets, at


def _loose_chunks(loose, limit=m.DEFAULT_CHUNK_SIZE):
    """Messages found outside chunks, grouped into chunks of about ``limit`` bytes."""
    group, size = [], 0
    for item in sorted(loose, key=lambda x: x[0]):
        group.append(item)
        size += len(item[2])
        if size >= limit:
            yield group
            group, size = [], 0
    if group:
        yield group


def write_recovered(src, s, path, metadata_text):
    """Write ``s``'s schemas, channels and intact chunks to a new file ``path``."""
    out = _Out(path)
    try:
        out.write(m.MAGIC + m.record(m.OP_HEADER, m.string('ros2') + m.string(m.LIBRARY)))
        schemas = [s.schemas[k].record() for k in sorted(s.schemas)]
        channels = [s.channels[k].record() for k in sorted(s.channels)]
        for rec in schemas + channels:
            out.write(rec)
        indexes = []
        for c in s.chunks:
            at = out.offset
            out.write(struct.pack('<BQ', m.OP_CHUNK, c.length - 9))  # a fresh record head
            out.copy(src, c.offset + 9, c.length - 9)
            offsets, end = _write_indexes(out, c.index)
            indexes.append({'start': c.start, 'end': c.end, 'offset': at, 'length': c.length,
                            'index_offsets': offsets, 'index_length': end - at - c.length,
                            'compression': c.compression, 'compressed_size': c.compressed_size,
                            'uncompressed_size': c.uncompressed_size})
        for group in _loose_chunks(s.loose):
            records = b''.join(r for _t, _c, r in group)
            index, pos = {}, 0
            for t, cid, r in group:
                index.setdefault(cid, []).append((t, pos))
                pos += len(r)
            start, end = group[0][0], max(t for t, _c, _r in group)
            at = out.offset
            out.write(struct.pack('<BQQQQI', m.OP_CHUNK, 40 + len(records), start, end,
                                  len(records), zlib.crc32(records)) + m.string('')
                      + struct.pack('<Q', len(records)) + records)
            length = out.offset - at
            offsets, iend = _write_indexes(out, index)
            indexes.append({'start': start, 'end': end, 'offset': at, 'length': length,
                            'index_offsets': offsets, 'index_length': iend - at - length,
                            'compression': '', 'compressed_size': len(records),
                            'uncompressed_size': len(records)})
        t_min, t_max = s.times()
        counts = {cid: s.counts.get(cid, 0) for cid in s.channels}
        out.write(m.summary_and_footer(out.offset, schemas, channels, indexes, counts, t_min,
                                       t_max, metadata_text))
        out.f.flush()
        os.fsync(out.f.fileno())
    finally:
        out.f.close()


def read_back(path, expect):
    """Read the new file through every check; return its message counts per channel, or raise
    BagError when they differ from ``expect``."""
    f = McapFile(path)
    try:
        got = {}
        for msg in f.messages():
            got[msg.channel] = got.get(msg.channel, 0) + 1
    finally:
        f.close()
    want = {k: v for k, v in expect.items() if v}
    if got != want:
        raise BagError(f'read-back of {path} found {sum(got.values())} messages, expected '
                       f'{sum(want.values())}; nothing was changed')
    return got


# -- metadata.yaml -----------------------------------------------------------------------------
def metadata_dict(storage, rel_paths, topics, t_min, t_max, compression_mode=''):
    """rosbag2 v9 ``rosbag2_bagfile_information``; ``topics``: [(name, type, qos yaml text,
    type hash, count)]; ``rel_paths``: a file name or a list of them."""
    rel_paths = [rel_paths] if isinstance(rel_paths, str) else list(rel_paths)
    count = sum(t[4] for t in topics)
    start = t_min if count else 0
    duration = max(0, t_max - t_min) if count else 0
    return {
        'version': 9,
        'storage_identifier': storage,
        'relative_file_paths': rel_paths,
        'duration': {'nanoseconds': duration},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': count,
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': name, 'type': mtype, 'serialization_format': 'cdr',
                'offered_qos_profiles': dump_qos_v9(parse_qos(qos) if qos else []),
                'type_description_hash': thash},
             'message_count': n}
            for name, mtype, qos, thash, n in topics],
        'compression_format': 'zstd' if compression_mode else '',
        'compression_mode': compression_mode,
        'files': [{'path': p, 'starting_time': {'nanoseconds_since_epoch': start},
                   'duration': {'nanoseconds': duration}, 'message_count': count}
                  for p in rel_paths[:1]],
        'custom_data': {'recovered': 'true'},
        'ros_distro': 'rosbags',
    }


def _yaml(data):
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    out = StringIO()
    yaml.dump(data, out)
    return out.getvalue()


def _metadata_text(bag):
    """The text of ``bag``/metadata.yaml: a regular file of at most 16 MiB, read without
    blocking; :class:`BagError` (naming the file) otherwise."""
    path = Path(bag) / 'metadata.yaml'
    try:
        return read_regular(str(path), MAX_METADATA_BYTES, '16 MiB').decode('utf8', 'replace')
    except FileProblem as e:
        raise BagError(f'{path}: {e}') from None


def _regular(path):
    """``path`` is a regular file (``stat`` only, so a FIFO or a device never blocks), else
    :class:`BagError` naming it."""
    try:
        regular_size(str(path), 1 << 62)
    except FileProblem as e:
        raise BagError(f'{path}: {e}') from None


def _read_metadata(bag):
    """The ``rosbag2_bagfile_information`` dict, or None when there is no usable one."""
    try:
        info = YAML(typ='safe').load(_metadata_text(bag))['rosbag2_bagfile_information']
        return info if isinstance(info, dict) else None
    except Exception:  # noqa: BLE001 - a missing or unreadable metadata.yaml is rebuilt
        return None


def _free_name(path):
    """``path`` if free, else ``path.1``, ``path.2``... (never overwrite an earlier original)."""
    path = Path(path)
    if not path.exists():
        return path
    i = 1
    while Path(f'{path}.{i}').exists():
        i += 1
    return Path(f'{path}.{i}')


def _keep_old_metadata(bag):
    meta = Path(bag) / 'metadata.yaml'
    if meta.exists():
        kept = _free_name(Path(bag) / 'metadata.yaml.orig')
        os.rename(meta, kept)
        return kept.name
    return ''


def _write_metadata(bag, info):
    """Write ``metadata.yaml`` (atomically); an existing one is kept as metadata.yaml.orig."""
    tmp = Path(bag) / 'metadata.yaml.tmp'
    tmp.write_text(_yaml({'rosbag2_bagfile_information': info}), 'utf8')
    kept = _keep_old_metadata(bag)
    os.replace(tmp, Path(bag) / 'metadata.yaml')
    return kept


def _check_space(directory, need):
    free = shutil.disk_usage(directory).free
    if free < need + (1 << 20):
        raise BagError(f'not enough space in {directory}: recovery writes a new file of about '
                       f'{need / 1e6:.1f} MB and {free / 1e6:.1f} MB are free; free some space '
                       'or copy the bag to a disk with room and recover the copy (nothing was '
                       'changed)')


def _rosbags_count(bag):
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        return sum(1 for _ in r.messages())


# -- the command -------------------------------------------------------------------------------
def _storage_files(bag):
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f'bag {bag} does not exist')
    if not bag.is_dir():
        raise BagError(f'{bag} is not a bag directory')
    meta = _read_metadata(bag)
    if meta and meta.get('relative_file_paths'):
        files = [bag / Path(p).name for p in meta['relative_file_paths']]
        if all(f.is_file() for f in files):
            return files
    for ext in ('.mcap', '.db3'):
        files = sorted(bag.glob('*' + ext))
        if files:
            for f in files:
                _regular(f)  # a FIFO would block the scan, a device never end
            return files
    raise BagError(f'{bag} holds no .mcap or .db3 file')


def recover(bag):
    """Make ``bag`` (a directory) readable again without destroying anything; return the
    report (a few lines saying what was found, kept, skipped and written where)."""
    files = _storage_files(bag)
    if files[0].suffix == '.db3':
        return _recover_sqlite(Path(bag), files[0])
    return _recover_mcap(Path(bag), files)


def _topics(s):
    topics = []
    counts = s.counts
    for cid, ch in sorted(s.channels.items()):
        sch = s.schemas.get(ch.schema_id)
        topics.append((ch.topic, sch.name if sch else '',
                       ch.metadata.get('offered_qos_profiles', ''),
                       ch.metadata.get('topic_type_hash', ''), counts.get(cid, 0)))
    return topics


def _describe(path, s):
    t0, t1 = s.times()
    secs = (t1 - t0) / 1e9 if s.message_count else 0.0
    lines = [f'{path.name} ({s.size} bytes): {s.message_count} messages in {len(s.chunks)} '
             f'chunks over {secs:.2f} s are intact']
    if s.first_bad_crc:
        lines.append(f'first bad CRC: {s.first_bad_crc}')
    for a, b, why in s.bad:
        lines.append(f'skipped bytes {a}..{b} ({b - a} bytes): {why}')
    by = {}
    for c in s.chunks:
        if c.found_by != 'scan':
            by[c.found_by] = by.get(c.found_by, 0) + 1
    if by.get('summary'):
        lines.append(f"{by['summary']} intact chunks after damage located by the summary's "
                     'chunk index (CRC checked)')
    if by.get('resync'):
        lines.append(f"{by['resync']} intact chunks after damage located by resynchronising on "
                     'record boundaries (CRC checked)')
    if s.tail:
        lines.append(f'{s.tail}: an unfinished recording (recorder killed?); that record is '
                     'incomplete and not kept')
    if not s.data_end and not s.tail and not s.bad:
        lines.append('the data section has no end record (recorder killed?)')
    if s.summary_error and s.data_end:
        lines.append(f'summary unusable: {s.summary_error}')
    lost = sum(len(e) for c in s.chunks for cid, e in c.index.items() if cid not in s.channels)
    if lost:
        lines.append(f'{lost} intact messages are on channels whose channel record was lost; '
                     'they cannot be given a topic and are not kept')
    if s.unchecked:
        lines.append(f'{s.unchecked} chunks carry no CRC: their records parse, their bytes '
                     'could not be verified')
    return lines


def _recover_mcap(bag, files):
    reports, plans = [], []
    for path in files:
        plans.append((path, scan_mcap(path)))
    meta = _read_metadata(bag)
    topics, t_min, t_max = [], 2**63 - 1, 0
    for _path, s in plans:
        topics += _topics(s)
        if s.message_count:
            a, b = s.times()
            t_min, t_max = min(t_min, a), max(t_max, b)
    merged = {}
    for name, mtype, qos, thash, n in topics:
        old = merged.get((name, mtype))
        merged[(name, mtype)] = (name, mtype, qos or (old[2] if old else ''), thash,
                                 n + (old[4] if old else 0))
    info = metadata_dict('mcap', [p.name for p, _ in plans], list(merged.values()), t_min,
                         t_max)
    if all(s.intact for _p, s in plans):
        lines = [f'{bag}: complete; every chunk CRC and the summary verified '
                 f'({sum(s.message_count for _p, s in plans)} messages); the data files are '
                 'unchanged']
        if meta is None:
            _write_metadata(bag, info)
            lines.append('metadata.yaml was missing or unreadable: written from the files')
        return '\n'.join(lines)
    for path, s in plans:
        lines = _describe(path, s)
        if s.intact:
            reports.append(f'{path.name}: complete and verified, unchanged')
            continue
        for c in s.chunks:
            for cid in [cid for cid in c.index if cid not in s.channels]:
                del c.index[cid]
        s.chunks = [c for c in s.chunks if c.index]
        _check_space(bag, sum(c.length for c in s.chunks) + sum(len(r) for *_x, r in s.loose))
        work = Path(tempfile.mkdtemp(prefix='.recover-', dir=bag))
        try:
            new = work / path.name
            src = Source(path)
            try:
                write_recovered(src, s, new, _yaml(info).strip())
            except OSError as e:
                raise BagError(f'cannot write the recovered file in {bag}: {e.strerror or e}; '
                               'nothing was changed') from None
            finally:
                src.close()
            got = read_back(new, s.counts)
            n = sum(got.values())
            single = len(plans) == 1
            if single:  # rosbags reads it too, as a bag of its own, before anything moves
                (work / 'metadata.yaml').write_text(
                    _yaml({'rosbag2_bagfile_information': info}), 'utf8')
                other = _rosbags_count(work)
                if other != n:
                    raise BagError(f'rosbags reads {other} messages from the recovered file, '
                                   f'not {n}; nothing was changed')
            orig = _free_name(path.with_name(path.name + '.orig'))
            os.rename(path, orig)
            os.rename(new, path)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        lines.append(f'wrote {path} ({n} messages; read back with every CRC checked'
                     + (', and by rosbags' if single else '') + f'); the original is kept '
                     f'unchanged as {orig.name}')
        reports.extend(lines)
    kept = _write_metadata(bag, info)
    reports.append('wrote metadata.yaml' + (f' (the old one is kept as {kept})' if kept else ''))
    if len(plans) > 1:
        total = _rosbags_count(bag)
        reports.append(f'rosbags reads {total} messages from the recovered bag')
    return f'{bag}: recovered\n  ' + '\n  '.join(reports)


# -- sqlite3 -----------------------------------------------------------------------------------
_SIDE_FILES = ('-journal', '-wal', '-shm')


def _recover_sqlite(bag, data):
    side = [Path(f'{data}{x}') for x in _SIDE_FILES if Path(f'{data}{x}').exists()]
    work = None
    try:
        if side:  # a hot journal (or WAL) is rolled back (replayed) on a copy, never in place
            parent = bag if os.access(bag, os.W_OK) else None
            work = Path(tempfile.mkdtemp(prefix='.recover-', dir=parent))
            _check_space(work, data.stat().st_size + sum(p.stat().st_size for p in side))
            for p in [data] + side:
                shutil.copyfile(p, work / p.name)
            db = sqlite3.connect(str(work / data.name))
        else:
            db = sqlite3.connect(f'file:{data}?mode=ro', uri=True)
        try:
            check = db.execute('PRAGMA quick_check').fetchone()[0]
            if check != 'ok':
                raise BagError(f'{data}: sqlite reports damage ({check}); it cannot be '
                               'recovered here (nothing was changed)')
            rows = db.execute('SELECT id, name, type, offered_qos_profiles, '
                              'type_description_hash FROM topics ORDER BY id').fetchall()
            stats = {r[0]: r[1:] for r in db.execute(
                'SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages '
                'GROUP BY topic_id')}
            first = db.execute('SELECT data FROM messages LIMIT 1').fetchone()
            new = None
            if side:
                new = bag / f'.{data.name}.recovered'
                if new.exists():
                    new.unlink()
                dst = sqlite3.connect(str(new))
                db.backup(dst)
                dst.close()
        finally:
            db.close()
    except sqlite3.DatabaseError as e:
        raise BagError(f'{data} is not a readable sqlite3 bag: {e} (nothing was changed)') \
            from None
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    topics = [(name, mtype, qos, thash, stats.get(tid, (0,))[0])
              for tid, name, mtype, qos, thash in rows]
    t_min = min((v[1] for v in stats.values()), default=0)
    t_max = max((v[2] for v in stats.values()), default=0)
    n = sum(t[4] for t in topics)
    # zstd frames start with 28 b5 2f fd; CDR starts with 00 01 00 00.
    comp = 'message' if first and bytes(first[0][:4]) == b'\x28\xb5\x2f\xfd' else ''
    info = metadata_dict('sqlite3', data.name, topics, t_min, t_max, comp)
    lines = [f'{data.name}: {n} committed messages on {len(topics)} topics']
    if new is not None:
        got = sqlite3.connect(str(new)).execute('SELECT COUNT(*) FROM messages').fetchone()[0]
        if got != n:
            new.unlink()
            raise BagError(f'read-back of the rolled-back copy found {got} messages, not {n}; '
                           'nothing was changed')
        orig = _free_name(data.with_name(data.name + '.orig'))
        os.rename(data, orig)
        for p in side:  # keeps the journal beside its database: the pair stays consistent
            os.rename(p, Path(f'{orig}{p.name[len(data.name):]}'))
        os.rename(new, data)
        lines.append(f'{", ".join(p.name for p in side)} present: the transaction it holds '
                     'was rolled back on a copy, which is now ' + data.name
                     + f'; the original is kept unchanged as {orig.name} (with its journal)')
    kept = _write_metadata(bag, info)
    other = _rosbags_count(bag)
    if other != n:
        raise BagError(f'rosbags reads {other} messages from {bag}, not {n}')
    lines.append('metadata.yaml rewritten' + (f' (the old one is kept as {kept})' if kept
                                                else '') + f'; rosbags reads {other} messages')
    return f'{bag}: recovered\n  ' + '\n  '.join(lines)


def check_bag(bag):
    """Raise :class:`BagError` with advice when ``bag`` is missing pieces a reader needs.

    Every file a reader would open (``metadata.yaml``, the storage files it lists, every
    ``.mcap`` and ``.db3``) must be a regular file, judged by ``stat`` before anything is
    opened, so a FIFO or a device in a bag cannot block the player; ``metadata.yaml`` is read
    without blocking and at most 16 MiB of it.
    """
    bag = Path(bag)
    if not bag.exists():
        raise BagError(f'bag {bag} does not exist')
    if not bag.is_dir():
        raise BagError(f'{bag} is not a bag directory (give the folder holding metadata.yaml)')
    if not os.path.lexists(bag / 'metadata.yaml'):
        raise BagError(f'{bag} has no metadata.yaml; if its recorder was killed, run '
                       f'`recorder --recover {bag}`')
    text = _metadata_text(bag)
    try:
        info = YAML(typ='safe').load(text)['rosbag2_bagfile_information']
        listed = [bag / Path(str(p)).name for p in info.get('relative_file_paths') or []]
    except Exception:  # noqa: BLE001 - the reader reports a malformed metadata.yaml itself
        listed = []
    for path in sorted({*listed, *bag.glob('*.mcap'), *bag.glob('*.db3')}):
        if os.path.lexists(path):
            _regular(path)
    for mcap in bag.glob('*.mcap'):
        with mcap.open('rb') as f:
            head = f.read(8)
            f.seek(max(0, mcap.stat().st_size - 8))
            tail = f.read(8)
        if head != m.MAGIC:
            raise BagError(f'{mcap} is not an MCAP file (bad magic bytes); run '
                           f'`recorder --recover {bag}` to keep its intact chunks')
        if tail != m.MAGIC:
            raise BagError(f'{mcap} is truncated (no MCAP footer); run '
                           f'`recorder --recover {bag}` to keep its complete chunks')
