"""Compiled (numba) kernels of the stream loop's per-tick work: packets and the readout.

Why compiled: a tick sleeps about 10 ms between runs, so its code and data are out of the
CPU caches each time it wakes, and every numpy call then costs 5-10 us instead of < 1 us
(benchmarks/bench_stream.py; the bare SDK loop it is compared with is one short Python
loop). One compiled call per step, over preallocated buffers, does the same work with a
much smaller footprint. The kernels do exactly what the numpy paths of bus.py do (the goal
sync write's bytes, the check and decoding of the position replies, the tracking check of
live.py); tests compare them with those paths and with the SDK's bytes
(tests/test_hw_stream_fast.py, tests/test_hw_live.py). numba comes with
librosa; if it cannot be loaded, bus.py keeps its numpy paths.

Signatures are given, so the kernels compile (or load from numba's cache) when this module
is imported: the bus imports it when it opens, never inside the stream loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from robodance.hardware.bus import _CRC16

CRC16 = np.array(_CRC16, dtype=np.uint16)

# position encodings (bus.py _pos_decode): little int32, little uint16, sign-magnitude (bit 15)
# little uint16, big uint16
ENC_I32_LE, ENC_U16_LE, ENC_SM15_LE, ENC_U16_BE = 0, 1, 2, 3


@njit("int64(uint8[:], int64, int64)", cache=True, nogil=True)
def crc16(buf, start, end):
    """Protocol 2.0 CRC-16 of buf[start:end] (as the SDK's updateCRC(0, ...))."""
    crc = 0
    for i in range(start, end):
        crc = ((crc << 8) & 0xFFFF) ^ CRC16[((crc >> 8) ^ buf[i]) & 0xFF]
    return crc


@njit("int64(float64[:], float64[:], float64[:], int64[:], int64[:], uint8[:], uint8[:], int64, boolean, uint8[:])",
      cache=True, nogil=True)
def goal_packet(servo_rad, center, tpr, tmin, tmax, ids, head, enc, p2, out):
    """Write the goal sync write into ``out``: ``head`` (the fixed header bytes), then per servo
    its id and ``clip(rint(center + rad * tpr), tmin, tmax)`` in encoding ``enc``, then the
    Protocol 2.0 CRC (``p2``) or the checksum of Protocol 1.0 / Feetech. Returns the packet
    length, or -1 when a Protocol 2.0 packet would need byte stuffing (FF FF FD after the
    header: the SDK path sends it)."""
    h = head.shape[0]
    for i in range(h):
        out[i] = head[i]
    p = h
    for i in range(servo_rad.shape[0]):
        t = np.int64(np.rint(center[i] + servo_rad[i] * tpr[i]))
        if t < tmin[i]:
            t = tmin[i]
        elif t > tmax[i]:
            t = tmax[i]
        out[p] = ids[i]
        p += 1
        if enc == ENC_I32_LE:
            w = t & 0xFFFFFFFF
            out[p] = w & 0xFF
            out[p + 1] = (w >> 8) & 0xFF
            out[p + 2] = (w >> 16) & 0xFF
            out[p + 3] = (w >> 24) & 0xFF
            p += 4
        else:
            if enc == ENC_SM15_LE and t < 0:
                w = ((-t) | 0x8000) & 0xFFFF
            else:
                w = t & 0xFFFF
            if enc == ENC_U16_BE:
                out[p] = (w >> 8) & 0xFF
                out[p + 1] = w & 0xFF
            else:
                out[p] = w & 0xFF
                out[p + 1] = (w >> 8) & 0xFF
            p += 2
    if p2:
        for i in range(4, p - 2):
            if out[i] == 0xFF and out[i + 1] == 0xFF and out[i + 2] == 0xFD:
                return -1
        c = crc16(out, 0, p)
        out[p] = c & 0xFF
        out[p + 1] = c >> 8
        return p + 2
    s = 0
    for i in range(2, p):
        s += out[i]
    out[p] = (~s) & 0xFF
    return p + 1


@njit("int64(uint8[:], int64, int64, boolean, int64, int64, int64, int64, int64, boolean[:], int64[:], "
      "float64[:], int64[:], int64[:], int64[:])", cache=True, nogil=True)
def accept_replies(buf, k, L, p2, size, enc, id_idx, err_idx, param_idx, pending, id_index, ticks, ids_out,
                   err_out, n_err):
    """Accept the leading clean replies among the ``k`` rows of ``L`` bytes in ``buf``: the
    right header and length, a valid CRC (``p2``) or checksum, the id of a pending servo,
    no id twice. For each accepted row r: ``ids_out[r]``, ``err_out[r]`` (its error byte) and
    ``ticks[id_index[id]]`` (the decoded position) are written; ``n_err[0]``: how many accepted
    rows have a non-zero error byte. Returns how many rows were accepted (the first unusual
    row and all after it are left for the SDK's parser)."""
    seen = np.zeros(256, dtype=np.bool_)
    n_err[0] = 0
    for r in range(k):
        o = r * L
        if p2:
            if not (buf[o] == 0xFF and buf[o + 1] == 0xFF and buf[o + 2] == 0xFD and buf[o + 3] == 0
                    and buf[o + 5] == ((size + 4) & 0xFF) and buf[o + 6] == ((size + 4) >> 8)
                    and buf[o + 7] == 0x55):
                return r
            if crc16(buf, o, o + L - 2) != (buf[o + L - 2] | (np.int64(buf[o + L - 1]) << 8)):
                return r
        else:
            if not (buf[o] == 0xFF and buf[o + 1] == 0xFF and buf[o + 3] == size + 2):
                return r
            s = 0
            for i in range(o + 2, o + L - 1):
                s += buf[i]
            if ((~s) & 0xFF) != buf[o + L - 1]:
                return r
        sid = buf[o + id_idx]
        if not pending[sid] or seen[sid]:
            return r
        seen[sid] = True
        q = o + param_idx
        if enc == ENC_I32_LE:
            v = np.int64(buf[q]) | (np.int64(buf[q + 1]) << 8) | (np.int64(buf[q + 2]) << 16) \
                | (np.int64(buf[q + 3]) << 24)
            if v >= 0x80000000:
                v -= 0x100000000
        elif enc == ENC_U16_BE:
            v = (np.int64(buf[q]) << 8) | np.int64(buf[q + 1])
        else:
            v = np.int64(buf[q]) | (np.int64(buf[q + 1]) << 8)
            if enc == ENC_SM15_LE and v & 0x8000:
                v = -(v & 0x7FFF)
        ticks[id_index[sid]] = v
        ids_out[r] = sid
        err_out[r] = buf[o + err_idx]
        if err_out[r]:
            n_err[0] += 1
    return k



@njit("int64(float64[:], float64[:], float64[:], float64[:], float64[:], int64[:], float64, int64)",
      cache=True, nogil=True)
def track(servo_rad, offset_rad, sign, present, prev, off_track, tol_rad, n_ticks):
    """The live loop's readout bookkeeping (live.LiveRun._check_readout), in place: for each
    finite reply, ``present = (servo_rad - offset) * sign`` and ``off_track`` counts the ticks
    in a row that it is more than ``tol_rad`` from the last command ``prev`` (reset when it is
    not). Returns the first joint off track for ``n_ticks`` ticks, or -1."""
    bad = -1
    for i in range(servo_rad.shape[0]):
        s = servo_rad[i]
        if math.isfinite(s):
            present[i] = (s - offset_rad[i]) * sign[i]
            if abs(present[i] - prev[i]) > tol_rad:
                off_track[i] += 1
            else:
                off_track[i] = 0
        if bad < 0 and off_track[i] >= n_ticks:
            bad = i
    return bad
