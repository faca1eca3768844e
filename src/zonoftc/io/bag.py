"""ROS 2 bags (rosbag2: MCAP or sqlite3 storage) read and written without a ROS install.

Reading (:class:`BagLog`): the topics of a :class:`zonoftc.io.logmap.LogMap` are read in the
bag's order (``rosbags``' AnyReader, which takes the message types a bag does not share with
ROS's standard set from the definitions the bag carries), their stamps put on one grid
(:mod:`zonoftc.io.timebase`) and the samples handed out in chunks (streamed: memory does not
grow with the bag). A message's time is its header stamp, or the time the recorder received it
where the stamp is zero. Sample 0 is the first grid point every mapped topic has reached
(messages stamped before it are skipped); a grid point a topic has no message for is a dropout
of the sensors on that topic (NaN readings), the torque and reference of the sample before
standing in for a missing torque or reference (the drive holds the last command).

``sensor_msgs/msg/JointState`` messages whose layout repeats (the same frame, joint names and
array lengths: what a driver publishes) are decoded in blocks by their byte offsets (numpy);
any other message, or a block whose layout changes, is decoded one by one (rosbags).

Writing (:func:`write_bag`): an MCAP bag (rosbag2 version 9) of three JointState topics,
``/zonoftc/hall`` (positions of S1H, S2H), ``/zonoftc/encoder`` (positions of S1E, S2E and, in
``effort``, the torque applied from that sample on) and ``/zonoftc/reference`` (the reference:
relative angles, speeds, torques), stamped with the sample times, and its map
(:data:`zonoftc.io.logmap.MAP_FILE`) in the bag's directory, written to a temporary directory
first and renamed into place.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from zonoftc.errors import ConfigError, OutputError
from zonoftc.io.logmap import MAP_FILE, ROBOTS, Channel, LogMap, load_map
from zonoftc.io.timebase import Grid, estimate_period

__all__ = ["EXPORT_JOINTS", "BagChunk", "BagLog", "export_map", "write_bag"]

JOINT_STATE = "sensor_msgs/msg/JointState"
#: Joint names of an exported bag (joint 1 and 2 of the model).
EXPORT_JOINTS = ("joint_1", "joint_2")
_FIELDS = ("position", "velocity", "effort")
#: Messages decoded per block.
_BLOCK = 8192


def _rosbags():
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    return AnyReader, Writer, StoragePlugin, Stores, get_typestore


@dataclass(frozen=True)
class BagChunk:
    """Samples k0 .. k0 + n − 1 of a bag on its grid: ``t`` (n,) [s], ``readings`` (n, 4)
    (NaN: dropout), ``torque`` (n, 2), ``x_ref`` (n, 4) and ``u_ref`` (n, 2) or None."""

    k0: int
    t: np.ndarray
    readings: np.ndarray
    torque: np.ndarray
    x_ref: np.ndarray | None
    u_ref: np.ndarray | None


# ------------------------------------------------------------------ decoding JointState
def _cdr_layout(raw: bytes) -> tuple[int, dict[str, tuple[int, int]], np.ndarray] | None:
    """Byte offsets of a CDR (little endian) JointState: (name count, {field: (offset,
    count)}, mask of the bytes that are not the stamp nor a number). None: not a plain
    little-endian message this walker knows."""
    if len(raw) < 12 or raw[1] != 1:  # encapsulation CDR_LE
        return None
    b = memoryview(raw)[4:]

    def u32(o):
        return int.from_bytes(b[o:o + 4], "little")

    o = 8  # stamp: int32 sec, uint32 nanosec
    o += 4 + u32(o)  # frame_id
    o = (o + 3) & ~3
    names = u32(o)
    o += 4
    for _ in range(names):
        o += 4 + u32(o)
        o = (o + 3) & ~3
    fields = {}
    keep = np.ones(len(raw), dtype=bool)
    keep[4:12] = False
    for f in _FIELDS:
        o = (o + 3) & ~3
        n = u32(o)
        o += 4
        if n:
            o = (o + 7) & ~7
        fields[f] = (4 + o, n)
        keep[4 + o:4 + o + 8 * n] = False
        o += 8 * n
    if 4 + o != len(raw) and not (len(raw) - (4 + o) < 4):
        return None
    return names, fields, keep


class _Stream:
    """One (topic, field) of the map: its connections, what to take of each message, and
    the samples decoded but not yet handed out."""

    def __init__(self, topic: str, field: str, wants: list[tuple[str, str]], conns) -> None:
        self.topic, self.field = topic, field
        self.name = topic + (f" (field {field})" if field else "")
        self.wants = wants  # (JointState field, joint name) per column
        self.conns = conns
        self.msgtype = conns[0].msgtype
        self.fast = self.msgtype == JOINT_STATE and not field
        self.layout = None  # (length, {field: (offset, n)}, keep mask, reference bytes, cols)
        self.raws: list[bytes] = []
        self.recv: list[int] = []
        self.blocks: list = []  # zonoftc.io.mcap_scan.Block of the fast MCAP scan
        self.k = np.zeros(0, dtype=np.int64)
        self.v = np.zeros((0, len(wants)))
        self.last = -1  # grid index of the stream's last decoded sample
        self.count = 0

    def columns(self, msg_names: list[str], arrays: dict[str, int]) -> list[tuple[str, int]]:
        """Index of each wanted (field, joint) in a message with these joint names and array
        lengths."""
        out = []
        for f, j in self.wants:
            if j not in msg_names:
                raise ConfigError(f"topic {self.name}: joint {j!r} is not in its messages (joints "
                                  f"{msg_names})")
            i = msg_names.index(j)
            if arrays[f] <= i:
                raise ConfigError(f"topic {self.name}: the messages have no {f} of joint {j!r} "
                                  f"({f} has {arrays[f]} values)")
            out.append((f, i))
        return out


class BagLog:
    """A ROS 2 bag read through its map (module docstring), streamed in chunks.

    Parameters
    ----------
    path : path
        The bag's directory (metadata.yaml and its storage file), or an ``.mcap`` file.
    logmap : LogMap, optional
        Default: the bag's own map, :data:`zonoftc.io.logmap.MAP_FILE` in its directory.
    period : float, optional
        The sampling period [s] (a scenario's dt); default the map's, else estimated.

    Raises
    ------
    ConfigError
        One line: the bag does not open, no map, a mapped topic not in the bag, a field the
        message type does not have, a joint or array the messages do not have, a period that
        is not the given one.
    """

    def __init__(self, path: str | Path, logmap: LogMap | None = None, *,
                 period: float | None = None, chunk: int = 65536) -> None:
        AnyReader, *_ = _rosbags()
        p = Path(path)
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such bag")
        if logmap is None:
            mp = (p if p.is_dir() else p.parent) / MAP_FILE
            if not mp.is_file():
                raise ConfigError(f"{p}: the bag has no {MAP_FILE}: give its map with --map")
            logmap = load_map(mp)
        self.path = p
        self.map = logmap
        self.chunk = int(chunk)
        try:
            self._reader = AnyReader([p])
            self._reader.open()
        except Exception as exc:  # rosbags raises its own error types per storage
            raise ConfigError(f"{p}: not a ROS 2 bag that opens: {exc}".splitlines()[0]) \
                from None
        try:
            self._setup(period)
        except BaseException:
            self._reader.close()
            raise

    # -------------------------------------------------------------- set-up
    def _setup(self, period: float | None) -> None:
        m, r = self.map, self._reader
        by_topic: dict[str, list] = {}
        for c in r.connections:
            by_topic.setdefault(c.topic, []).append(c)
        wants: dict[tuple[str, str], list[tuple[str, str]]] = {}
        self._sensor_col: list[tuple[tuple[str, str], int]] = []
        for _name, ch in m.sensors:
            w = wants.setdefault((ch.topic, ch.field), [])
            self._sensor_col.append(((ch.topic, ch.field), len(w)))
            w.append(("position", ch.joints[0]))
        t = m.torque
        w = wants.setdefault((t.topic, t.field), [])
        self._torque_col = ((t.topic, t.field), len(w))
        w += [("effort", j) for j in t.joints]
        self._ref_col = None
        if m.reference is not None:
            rf = m.reference
            w = wants.setdefault((rf.topic, rf.field), [])
            self._ref_col = ((rf.topic, rf.field), len(w))
            w += [(f, j) for f in _FIELDS for j in rf.joints]
        self.streams: dict[tuple[str, str], _Stream] = {}
        for (topic, field), ws in wants.items():
            if topic not in by_topic:
                raise ConfigError(f"{self.path}: topic {topic!r} of the map is not in the bag "
                                  f"(topics: {sorted(by_topic)})")
            conns = by_topic[topic]
            s = _Stream(topic, field, ws, conns)
            if field:
                self._check_field(s)
            elif s.msgtype != JOINT_STATE:
                raise ConfigError(f"{self.path}: topic {topic!r} carries {s.msgtype}, not a "
                                  f"{JOINT_STATE}: name the JointState field in the map")
            self.streams[(topic, field)] = s
        self._conns = [c for s in self.streams.values() for c in s.conns]
        # the period and the grid: from the first stamps of every stream
        first = self._first_stamps(1000)
        given = period if period is not None else m.period
        est = estimate_period(first[next(iter(self.streams))], self.streams[
            next(iter(self.streams))].name)
        if given is not None and abs(est - given) > 0.1 * given:
            raise ConfigError(f"{self.path}: the bag's period {est * 1e3:g} ms is not the "
                              f"{'scenario' if period is not None else 'map'}'s "
                              f"{given * 1e3:g} ms")
        self.dt = float(given if given is not None else est)
        start = max(float(v[0]) for v in first.values())
        ref = first[max(first, key=lambda key: float(first[key][0]))]
        g = Grid.fit(ref[ref >= start - 0.5 * self.dt], self.dt)
        self.grid = Grid(t0=round(g.t0 * 1e9) / 1e9, dt=self.dt)
        counts = {key: sum(c.msgcount for c in s.conns) for key, s in self.streams.items()}
        self.message_counts = counts
        # the bag's end from the receive time of its last message: the samples on the grid,
        # known exactly after the last chunk (:attr:`steps`)
        last = (self._reader.end_time - 1) * 1e-9
        #: Samples on the grid, estimated from the bag's end.
        self.steps_estimate = max(1, round((last - self.grid.t0) / self.dt) + 1)
        #: A stream has fewer messages than the grid has samples (less one: a receive time
        #: may lag its stamp by a period): the replay's re-admission is then on.
        self.has_gaps = any(n < self.steps_estimate - 1 for n in counts.values())
        self.steps: int | None = None

    def _check_field(self, s: _Stream) -> None:
        ts = self._reader.typestore
        try:
            fields = ts.fielddefs[s.msgtype][1]
        except KeyError:
            raise ConfigError(f"{self.path}: message type {s.msgtype} of {s.topic!r} has no "
                              "definition in the bag") from None
        names = {f[0]: f for f in fields}
        if s.field not in names:
            raise ConfigError(f"{self.path}: {s.msgtype} of {s.topic!r} has no field "
                              f"{s.field!r} (fields: {sorted(names)})")
        desc = names[s.field][1]
        inner = desc[1][0] if isinstance(desc[1], tuple) else desc[1]
        if "JointState" not in str(inner):
            raise ConfigError(f"{self.path}: field {s.field!r} of {s.msgtype} on {s.topic!r} "
                              f"is not a JointState ({inner})")

    def _stamp_of(self, msg, recv: int) -> float:
        st = msg.header.stamp
        ns = int(st.sec) * 1_000_000_000 + int(st.nanosec)
        return (ns if ns != 0 else recv) * 1e-9

    def _first_stamps(self, n: int) -> dict[tuple[str, str], np.ndarray]:
        out: dict[tuple[str, str], list[float]] = {k: [] for k in self.streams}
        r = self._reader
        for s in self.streams.values():
            for conn, recv, raw in r.messages(connections=s.conns):
                msg = self._joint_state(s, r.deserialize(raw, conn.msgtype))
                out[(s.topic, s.field)].append(self._stamp_of(msg, recv))
                if len(out[(s.topic, s.field)]) >= n:
                    break
        for key, v in out.items():
            if not v:
                raise ConfigError(f"{self.path}: topic {key[0]!r} has no messages")
        return {k: np.array(v) for k, v in out.items()}

    def _joint_state(self, s: _Stream, msg):
        if not s.field:
            return msg
        if not hasattr(msg, s.field):
            raise ConfigError(f"{self.path}: a message on {s.topic!r} has no field {s.field!r}")
        js = getattr(msg, s.field)
        if not all(hasattr(js, f) for f in ("header", "name", *_FIELDS)):
            raise ConfigError(f"{self.path}: field {s.field!r} on {s.topic!r} is not a "
                              "JointState")
        return js

    # -------------------------------------------------------------- decoding
    def _decode(self, s: _Stream) -> None:
        """Decode the stream's pending messages onto the grid."""
        batches = []
        if s.raws:
            batches.append((s.raws, None, np.asarray(s.recv, dtype=np.int64)))
            s.raws, s.recv = [], []
        for b in s.blocks:
            batches.append((None, b, b.log_time))
        s.blocks = []
        for raws, block, recv in batches:
            stamps, vals = self._decode_batch(s, raws, block, recv)
            self._place(s, stamps, vals)

    def _decode_batch(self, s: _Stream, raws, block, recv):
        stamps = vals = None
        if s.fast:
            if s.layout is None:
                s.layout = self._layout(s, raws[0] if raws is not None else block.raws()[0])
            L = s.layout[0] if s.layout is not None else -1
            buf = None
            if block is not None:
                buf = block.uniform()
                if buf is not None and buf.shape[1] != L:
                    buf = None
            elif L > 0 and sum(map(len, raws)) == len(raws) * L and min(map(len, raws)) == L:
                buf = np.frombuffer(b"".join(raws), dtype=np.uint8).reshape(len(raws), L)
            if buf is not None:
                m = buf.shape[0]
                _, offs, keep, ref, cols = s.layout
                if np.array_equal(buf[:, keep], np.broadcast_to(ref, (m, ref.shape[0]))):
                    sec = np.ascontiguousarray(buf[:, 4:8]).view("<i4").ravel()
                    nsec = np.ascontiguousarray(buf[:, 8:12]).view("<u4").ravel()
                    ns = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)
                    ns = np.where(ns == 0, recv, ns)
                    stamps = ns * 1e-9
                    vals = np.empty((m, len(cols)))
                    for c, (f, i) in enumerate(cols):
                        o = offs[f][0] + 8 * i
                        vals[:, c] = np.ascontiguousarray(buf[:, o:o + 8]).view("<f8").ravel()
        if stamps is None:
            if raws is None:
                raws = block.raws()
            m = len(raws)
            stamps = np.empty(m)
            vals = np.empty((m, len(s.wants)))
            r = self._reader
            for i, (raw, rt) in enumerate(zip(raws, recv.tolist(), strict=True)):
                msg = self._joint_state(s, r.deserialize(raw, s.msgtype))
                stamps[i] = self._stamp_of(msg, rt)
                arrays = {f: len(getattr(msg, f)) for f in _FIELDS}
                cols = s.columns(list(msg.name), arrays)
                for c, (f, j) in enumerate(cols):
                    vals[i, c] = getattr(msg, f)[j]
        return stamps, vals

    def _place(self, s: _Stream, stamps: np.ndarray, vals: np.ndarray) -> None:
        start = self.grid.t0 - self.grid.tolerance * self.dt
        if s.last < 0:  # before the log's first sample: skipped
            keep = stamps >= start
            stamps, vals = stamps[keep], vals[keep]
            if not stamps.size:
                return
        k = self.grid.index(stamps, f"{self.path}: topic {s.name}", s.last)
        s.last = int(k[-1])
        s.count += k.shape[0]
        s.k = np.concatenate([s.k, k])
        s.v = np.concatenate([s.v, vals])

    def _layout(self, s: _Stream, raw: bytes):
        lay = _cdr_layout(raw)
        msg = self._reader.deserialize(raw, s.msgtype)
        arrays = {f: len(getattr(msg, f)) for f in _FIELDS}
        cols = s.columns(list(msg.name), arrays)
        if lay is None:
            return None
        _, offs, keep = lay
        b = np.frombuffer(raw, dtype=np.uint8)
        # check the walker against rosbags on this message
        for f, i in cols:
            o = offs[f][0] + 8 * i
            if b[o:o + 8].view("<f8")[0] != getattr(msg, f)[i] and not np.isnan(
                    getattr(msg, f)[i]):
                return None
        return len(raw), offs, keep, b[keep].copy(), cols

    # -------------------------------------------------------------- chunks
    def chunks(self) -> Iterator[BagChunk]:
        """The bag's samples from sample 0 in chunks (of about ``chunk`` samples).

        Raises
        ------
        ConfigError
            Stamps out of order, off the grid or with a gap (naming the topic and the time),
            a non-finite torque, a topic that ends long before the others.
        """
        r = self._reader
        streams = self.streams
        by_conn: dict[int, list[_Stream]] = {}
        for s in streams.values():
            for c in s.conns:
                by_conn.setdefault(c.id, []).append(s)
        k0 = 0
        pending = 0
        hold_tau = None
        hold_ref = None
        mcap = self._mcap_file()
        try:
            if mcap is not None:  # the fast scan (zonoftc.io.mcap_scan)
                from zonoftc.io.mcap_scan import scan

                by_topic: dict[str, list[_Stream]] = {}
                for st in streams.values():
                    by_topic.setdefault(st.topic, []).append(st)
                for topics, blocks in scan(mcap, set(by_topic)):
                    for cid, b in blocks.items():
                        for st in by_topic[topics[cid]]:
                            st.blocks.append(b)
                        pending += b.offset.shape[0]
                    if pending < _BLOCK:
                        continue
                    pending = 0
                    yield from self._ready(streams, k0, hold_tau, hold_ref, out := [])
                    k0, hold_tau, hold_ref = out[0]
            else:
                for conn, recv, raw in r.messages(connections=self._conns):
                    for s in by_conn[conn.id]:
                        s.raws.append(raw)
                        s.recv.append(recv)
                    pending += 1
                    if pending < _BLOCK:
                        continue
                    pending = 0
                    yield from self._ready(streams, k0, hold_tau, hold_ref, out := [])
                    k0, hold_tau, hold_ref = out[0]
            for st in streams.values():
                self._decode(st)
            end = max(st.last for st in streams.values()) + 1
            for st in streams.values():
                if end - 1 - st.last > self.grid.max_missing:
                    raise ConfigError(
                        f"{self.path}: topic {st.name} ends at sample {st.last} (t = "
                        f"{self.grid.t0 + st.last * self.dt:.6f} s), "
                        f"{end - 1 - st.last} samples before the log's last")
            while k0 < end:
                k1 = min(end, k0 + self.chunk)
                c, hold_tau, hold_ref = self._emit(k0, k1, hold_tau, hold_ref)
                yield c
                k0 = k1
            self.steps = end
        finally:
            self.close()

    def _ready(self, streams, k0, hold_tau, hold_ref, out: list):
        """Decode the pending messages and yield the chunks every stream has passed; the new
        (k0, held torque, held reference) go to ``out``."""
        for st in streams.values():
            self._decode(st)
        ready = min(st.last for st in streams.values())
        while ready - k0 + 1 >= self.chunk:
            c, hold_tau, hold_ref = self._emit(k0, k0 + self.chunk, hold_tau, hold_ref)
            yield c
            k0 += self.chunk
        out.append((k0, hold_tau, hold_ref))

    def _mcap_file(self) -> Path | None:
        """The bag's one MCAP file when every stream is a plain JointState (the fast scan),
        else None (rosbags reads it)."""
        if not all(st.fast for st in self.streams.values()):
            return None
        p = self.path
        files = [p] if p.is_file() else sorted(p.glob("*.mcap"))
        if len(files) != 1 or files[0].suffix != ".mcap" or (p.is_dir() and any(p.glob("*.db3"))):
            return None
        return files[0]

    def _take(self, s: _Stream, k0: int, k1: int) -> tuple[np.ndarray, np.ndarray]:
        """(k1 − k0, columns) values of samples k0..k1−1 (NaN where missing), and the present
        mask; the stream keeps the later samples."""
        n = k1 - k0
        out = np.full((n, s.v.shape[1]), np.nan)
        here = np.zeros(n, dtype=bool)
        sel = s.k < k1
        idx = s.k[sel] - k0
        out[idx] = s.v[sel]
        here[idx] = True
        s.k, s.v = s.k[~sel], s.v[~sel]
        return out, here

    def _emit(self, k0, k1, hold_tau, hold_ref):
        n = k1 - k0
        got = {key: self._take(s, k0, k1) for key, s in self.streams.items()}
        y = np.empty((n, 4))
        for si, (key, col) in enumerate(self._sensor_col):
            y[:, si] = got[key][0][:, col]
        key, col = self._torque_col
        tau, here = got[key][0][:, col:col + 2], got[key][1]
        tau, hold_tau = _hold(tau, here, hold_tau, f"{self.path}: torque topic "
                              f"{self.streams[key].name}", self.grid, k0)
        bad = np.flatnonzero(~np.all(np.isfinite(tau), axis=1))
        if bad.size:
            raise ConfigError(f"{self.path}: torque on {self.streams[key].name} at t = "
                              f"{self.grid.t0 + (k0 + int(bad[0])) * self.dt:.6f} s is not "
                              "finite")
        x_ref = u_ref = None
        if self._ref_col is not None:
            key, col = self._ref_col
            v, here = got[key][0][:, col:col + 6], got[key][1]
            v, hold_ref = _hold(v, here, hold_ref, f"{self.path}: reference topic "
                                f"{self.streams[key].name}", self.grid, k0)
            if not np.all(np.isfinite(v)):
                i = int(np.flatnonzero(~np.all(np.isfinite(v), axis=1))[0])
                raise ConfigError(f"{self.path}: reference on {self.streams[key].name} at t = "
                                  f"{self.grid.t0 + (k0 + i) * self.dt:.6f} s is not finite "
                                  "(positions, velocities and efforts of both joints needed)")
            q, qd, u_ref = v[:, 0:2], v[:, 2:4], np.ascontiguousarray(v[:, 4:6])
            # relative joint angles -> absolute (eq. 2)
            x_ref = np.column_stack([q[:, 0], q[:, 0] + q[:, 1], qd[:, 0], qd[:, 0] + qd[:, 1]])
        return (BagChunk(k0, self.grid.times(k0, k1), y, np.ascontiguousarray(tau), x_ref,
                         u_ref), hold_tau, hold_ref)

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None


def _hold(v: np.ndarray, here: np.ndarray, last, name: str, grid: Grid, k0: int):
    """Missing rows of ``v`` take the row before (``last``: the previous chunk's last)."""
    if here.all():
        return v, v[-1].copy()
    idx = np.where(here, np.arange(v.shape[0]), -1)
    np.maximum.accumulate(idx, out=idx)
    if idx[0] < 0:
        if last is None:
            raise ConfigError(f"{name}: no message at the log's first sample (t = "
                              f"{grid.t0 + k0 * grid.dt:.6f} s)")
        v = np.vstack([last[None, :], v])
        idx = idx + 1
        out = v[idx]
    else:
        out = v[idx]
    return out, out[-1].copy()


# ------------------------------------------------------------------ writing
def export_map(robot: str = "crs_a465", period: float | None = None) -> LogMap:
    """The map of a bag written by :func:`write_bag`."""
    hall, enc = "/zonoftc/hall", "/zonoftc/encoder"
    sensors = []
    for name in ROBOTS[robot]:
        j = EXPORT_JOINTS[int(name[1]) - 1]
        sensors.append((name, Channel(hall if name.endswith("H") else enc, "", (j,))))
    return LogMap(robot=robot, sensors=tuple(sensors), torque=Channel(enc, "", EXPORT_JOINTS),
                  reference=Channel("/zonoftc/reference", "", EXPORT_JOINTS), period=period)


def _serialize_block(ts, JS, H, Tm, ns: np.ndarray, position, velocity, effort) -> list[bytes]:
    """CDR bytes of JointStates with these stamps (m,) and arrays (m, 2) or None (empty):
    one message through rosbags, the others by its byte layout (numpy)."""
    m = ns.shape[0]

    def arr(a, i):
        return np.zeros(0) if a is None else np.array(a[i], dtype=float)

    first = ts.serialize_cdr(JS(header=H(stamp=Tm(sec=int(ns[0] // 10**9),
                                                   nanosec=int(ns[0] % 10**9)), frame_id=""),
                                name=list(EXPORT_JOINTS), position=arr(position, 0),
                                velocity=arr(velocity, 0), effort=arr(effort, 0)), JS.__msgtype__)
    lay = _cdr_layout(bytes(first))
    L = len(first)
    buf = np.tile(np.frombuffer(bytes(first), dtype=np.uint8), (m, 1))
    sec = (ns // 1_000_000_000).astype("<i4")
    nsec = (ns % 1_000_000_000).astype("<u4")
    buf[:, 4:8] = sec.view(np.uint8).reshape(m, 4)
    buf[:, 8:12] = nsec.view(np.uint8).reshape(m, 4)
    for f, a in (("position", position), ("velocity", velocity), ("effort", effort)):
        if a is None:
            continue
        o, n = lay[1][f]
        buf[:, o:o + 8 * n] = np.ascontiguousarray(a, dtype="<f8").view(np.uint8).reshape(m, 8 * n)
    flat = buf.tobytes()
    return [flat[i * L:(i + 1) * L] for i in range(m)]


def write_bag(directory: str | Path, t: np.ndarray, readings: np.ndarray, torque: np.ndarray,
              x_ref: np.ndarray | None = None, u_ref: np.ndarray | None = None, *,
              dt: float | None = None) -> Path:
    """Write an MCAP bag of the samples (N rows; module docstring) and its map.

    ``t`` (N,) [s], ``readings`` (N, 4) S1H, S1E, S2H, S2E [rad], ``torque`` (N, 2) applied
    over [t_k, t_{k+1}) [N m], ``x_ref`` (N, 4) absolute angles and speeds (eq. 2) and
    ``u_ref`` (N, 2), optional. A NaN reading is written as NaN.

    Raises
    ------
    OutputError
        ``directory`` exists, or the bag could not be written (nothing is left behind).
    """
    _, Writer, StoragePlugin, Stores, get_typestore = _rosbags()
    d = Path(directory)
    if d.exists():
        raise OutputError(f"{d}: exists; a bag is written to a new directory")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    JS = ts.types[JOINT_STATE]
    H = ts.types["std_msgs/msg/Header"]
    Tm = ts.types["builtin_interfaces/msg/Time"]
    t = np.asarray(t, dtype=float)
    y = np.asarray(readings, dtype=float)
    tau = np.asarray(torque, dtype=float)
    ns_all = np.rint(t * 1e9).astype(np.int64)
    tmp = d.parent / f".{d.name}.tmp-{os.getpid()}"
    try:
        tmp.mkdir(parents=True)
        bag = tmp / d.name
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            ch = {name: w.add_connection(name, JS.__msgtype__, typestore=ts)
                  for name in ("/zonoftc/hall", "/zonoftc/encoder", "/zonoftc/reference")}
            n = t.shape[0]
            for a in range(0, n, _BLOCK):
                b = min(n, a + _BLOCK)
                ns = ns_all[a:b]
                blocks = [
                    (ch["/zonoftc/hall"], _serialize_block(ts, JS, H, Tm, ns, y[a:b, [0, 2]],
                                                           None, None)),
                    (ch["/zonoftc/encoder"], _serialize_block(ts, JS, H, Tm, ns, y[a:b, [1, 3]],
                                                              None, tau[a:b])),
                ]
                if x_ref is not None:
                    xr = np.asarray(x_ref[a:b], dtype=float)
                    q = np.column_stack([xr[:, 0], xr[:, 1] - xr[:, 0]])
                    qd = np.column_stack([xr[:, 2], xr[:, 3] - xr[:, 2]])
                    blocks.append((ch["/zonoftc/reference"], _serialize_block(
                        ts, JS, H, Tm, ns, q, qd, np.asarray(u_ref[a:b], dtype=float))))
                for i in range(b - a):
                    for conn, msgs in blocks:
                        w.write(conn, int(ns[i]), msgs[i])
        lm = export_map(period=dt)
        if x_ref is None:
            lm = LogMap(robot=lm.robot, sensors=lm.sensors, torque=lm.torque, period=dt)
        (bag / MAP_FILE).write_text(lm.to_toml(), encoding="utf-8")
        os.replace(bag, d)
    except OSError as exc:
        raise OutputError(f"{d}: the bag could not be written: {exc}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return d
