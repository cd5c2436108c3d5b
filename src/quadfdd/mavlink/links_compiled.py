"""The links of a fleet, compiled: `quadfdd.mavlink.vehicles.Vehicles`' routing and each vehicle's
`quadfdd.mavlink.link.Link` over one datagram's rows in one call (numba; imported only when it is installed).

The state of every system id lives in arrays (`quadfdd.mavlink.fleet_links.LinkArrays` makes them and reads
the counts back): which systems are watched, their counts, per component its last HEARTBEAT and ignored
packets, and per autopilot component a track of its sequence numbers (`Link`'s `_Sequence`: the last
number, the 256 numbers' last packet and digest, the autopilot clock's mark and clean intervals). The rules
are `Link.admit_type`'s and `Vehicles.admit`'s, line for line; `tests/test_stream_paths.py` holds the counts
and the admitted packets equal to theirs.
"""

from __future__ import annotations

import numba
import numpy as np

# the columns of a row (`quadfdd.mavlink.wire_compiled.scan_frames`'s; a row built from a message has the same)
MSGID, SEQ, SYSTEM, COMPONENT, CRC, F1, F2 = 3, 5, 6, 7, 8, 9, 10
#: the message id of a row that is no packet (``BAD_DATA``), and of a packet of an id the dialect does not know
BAD_ID, UNKNOWN_ID = -1, -2
#: `code_of`: what a message id is to the links
OTHER, HEARTBEAT, ATTITUDE = 0, 1, 2
# per system id (`systems`): watched, and the counts of its link
WATCHED, UNKNOWN, LOST, DUPLICATES, PACKETS, N_SYSTEM = range(6)
# per system and component (`components`): its last HEARTBEAT (had one, type, autopilot), packets ignored, track
HB, HB_TYPE, HB_AUTOPILOT, OTHER_COMPONENTS, TRACK, N_COMPONENT = range(6)
# per track (`tracks`)
LAST_SEQ, INDEX, PENDING_LOST, COUNT, RESYNCED, HAS_MARK, MARK_MS, MARK_COUNT, MARK_LOST, CLEAN_MS, CLEAN_PACKETS, \
    N_TRACK = range(12)
# `meta`: the fleet's counts, then `other_systems` (256 counts), then the systems watched since `N_NEW` was reset
ALL, UNDECODABLE, BEFORE_VEHICLE, N_TRACKS, N_NEW, OTHER_SYSTEMS = 0, 1, 2, 3, 4, 8
NEW = OTHER_SYSTEMS + 256
META_SIZE = NEW + 256


@numba.njit(cache=True, inline="always")
def _is_autopilot(mav_type, autopilot, not_vehicle):
    """`quadfdd.mavlink.systems.heartbeat_is_autopilot`."""
    return autopilot != 8 and not_vehicle[mav_type & 255] == 0


@numba.njit(cache=True)
def _clock(tracks, t, ms, rate_min_ms, gap_max_ms, restart_ms):
    """`Link`'s `_Sequence.clock`: packets lost in the interval that ends with this ATTITUDE beyond the numbers."""
    extra = 0
    if tracks[t, HAS_MARK]:
        ms0, count0, lost0 = tracks[t, MARK_MS], tracks[t, MARK_COUNT], tracks[t, MARK_LOST]
        dms, packets = ms - ms0, tracks[t, COUNT] - count0
        lost = tracks[t, PENDING_LOST] - lost0
        if dms <= 0:
            if dms < -restart_ms:
                tracks[t, MARK_MS], tracks[t, MARK_COUNT], tracks[t, MARK_LOST] = ms, tracks[t, COUNT], tracks[t, PENDING_LOST]
            return 0
        if dms <= gap_max_ms:
            if lost == 0 and not tracks[t, RESYNCED]:
                tracks[t, CLEAN_MS] += dms
                tracks[t, CLEAN_PACKETS] += packets
            elif tracks[t, CLEAN_MS] >= rate_min_ms:
                deficit = tracks[t, CLEAN_PACKETS] / tracks[t, CLEAN_MS] * dms - packets
                if tracks[t, RESYNCED]:
                    extra = max(0, np.int64(np.rint(deficit)))
                else:
                    extra = 256 * max(0, np.int64(np.rint(deficit / 256)))
    tracks[t, COUNT] += extra
    tracks[t, PENDING_LOST] += extra
    tracks[t, RESYNCED] = 0
    tracks[t, HAS_MARK] = 1
    tracks[t, MARK_MS], tracks[t, MARK_COUNT], tracks[t, MARK_LOST] = ms, tracks[t, COUNT], tracks[t, PENDING_LOST]
    return extra


@numba.njit(cache=True)
def _follow(tracks, seen, t, seq, msgid, crc):
    """`Link`'s `_Sequence.follow`: (fresh, the change of the lost count)."""
    tracks[t, INDEX] += 1
    lost = 0
    last = tracks[t, LAST_SEQ]
    if last >= 0:
        ahead = (seq - last) & 255
        index = seen[t, seq, 0]
        same = index >= 0 and seen[t, seq, 1] == msgid and seen[t, seq, 2] == crc
        age = tracks[t, INDEX] - index if index >= 0 else -1
        behind = ahead == 0 or ahead >= 128
        if behind and index >= 0 and age < 256 and same:
            return False, 0
        if ahead >= 128 and (index < 0 or age > 128):
            lost = -1 if tracks[t, PENDING_LOST] > 0 else 0
            tracks[t, PENDING_LOST] += lost
            seen[t, seq, 0], seen[t, seq, 1], seen[t, seq, 2] = tracks[t, INDEX], msgid, crc
            tracks[t, COUNT] += 1 + lost
            return True, lost
        lost = (ahead - 1) % 256
        tracks[t, PENDING_LOST] += lost
    tracks[t, LAST_SEQ] = seq
    seen[t, seq, 0], seen[t, seq, 1], seen[t, seq, 2] = tracks[t, INDEX], msgid, crc
    tracks[t, COUNT] += 1 + lost
    return True, lost


@numba.njit(cache=True)
def admit_row(rows, i, now, timed, slot, code_of, not_vehicle, rules, systems, components, tracks, last_time, seen,
              hits, meta):
    """Route and admit ``rows[i]`` (see `admit_rows`; `timed`: `now` is a time, not NaN): the system id of a new
    packet of a watched vehicle's autopilot, else 0, every count kept; -1 when the tracks ran out (nothing
    counted: the row is taken again once they have grown)."""
    msgid = rows[i, MSGID]
    if msgid == BAD_ID:
        meta[UNDECODABLE] += 1
        return 0
    system, component = rows[i, SYSTEM], rows[i, COMPONENT]
    unknown = msgid == UNKNOWN_ID
    code = OTHER if unknown else code_of[msgid]
    f1, f2 = rows[i, F1], rows[i, F2]
    if not systems[system, WATCHED]:
        if meta[ALL] == 0:
            meta[OTHER_SYSTEMS + system] += 1
            return 0
        if code != HEARTBEAT or not _is_autopilot(f1, f2, not_vehicle):
            meta[BEFORE_VEHICLE] += 1
            return 0
        systems[system, WATCHED] = 1
        meta[NEW + meta[N_NEW]] = system
        meta[N_NEW] += 1
    # the vehicle's Link.admit_type
    if unknown:
        systems[system, UNKNOWN] += 1
    if code == HEARTBEAT:
        components[system, component, HB] = 1
        components[system, component, HB_TYPE], components[system, component, HB_AUTOPILOT] = f1, f2
    if components[system, component, HB]:
        autopilot = _is_autopilot(components[system, component, HB_TYPE],
                                  components[system, component, HB_AUTOPILOT], not_vehicle)
    else:
        autopilot = component == 1
    if not autopilot:
        if not unknown:
            components[system, component, OTHER_COMPONENTS] += 1
        return 0
    t = components[system, component, TRACK]
    if t < 0:
        if meta[N_TRACKS] >= tracks.shape[0]:
            if unknown:  # counted again when the row is taken again
                systems[system, UNKNOWN] -= 1
            return -1
        t = components[system, component, TRACK] = meta[N_TRACKS]
        meta[N_TRACKS] += 1
    if not unknown:
        hits[system, slot] += 1
    if timed:
        if last_time[t] == last_time[t] and now - last_time[t] > rules[0]:
            tracks[t, LAST_SEQ], tracks[t, RESYNCED] = -1, 1
        last_time[t] = now
    seq, crc = rows[i, SEQ], rows[i, CRC]
    last = tracks[t, LAST_SEQ]
    if last >= 0 and (seq - last) & 255 == 1:
        tracks[t, INDEX] += 1
        tracks[t, LAST_SEQ] = seq
        seen[t, seq, 0], seen[t, seq, 1], seen[t, seq, 2] = tracks[t, INDEX], msgid, crc
        tracks[t, COUNT] += 1
        fresh, lost = True, 0
    else:
        fresh, lost = _follow(tracks, seen, t, seq, msgid, crc)
    if fresh and code == ATTITUDE:
        lost += _clock(tracks, t, f1, np.int64(rules[1]), np.int64(rules[2]), np.int64(rules[3]))
    systems[system, LOST] += lost
    if not fresh:
        systems[system, DUPLICATES] += 1
        return 0
    systems[system, PACKETS] += 1
    return 0 if unknown else system


@numba.njit(cache=True)
def admit_rows(rows, start, now, slot, code_of, not_vehicle, rules, systems, components, tracks, last_time, seen,
               hits, meta, admitted):
    """Route and admit ``rows[start:]`` (one datagram's, received at `now` s, NaN for a recorded stream, from
    the address numbered `slot` in `hits`) up to and with the first ATTITUDE admitted (only an ATTITUDE
    completes a sample): ``admitted[i]`` the system id of a new packet of a watched vehicle's autopilot, else
    0, every count kept (`admit_row`). Returns ``(stop, status)``: the rows before `stop` were taken; status 0
    at the end, 1 after an ATTITUDE admitted, 2 when the tracks ran out at `stop` (`LinkArrays` grows them and
    calls again from there). `rules`: ``SEQUENCE_RESYNC_S, CLOCK_RATE_MIN_MS, CLOCK_GAP_MAX_MS, CLOCK_RESTART_MS``."""
    timed = now == now
    for i in range(start, rows.shape[0]):
        admitted[i] = 0
        system = admit_row(rows, i, now, timed, slot, code_of, not_vehicle, rules, systems, components, tracks,
                           last_time, seen, hits, meta)
        if system < 0:
            return i, 2
        admitted[i] = system
        if system and code_of[rows[i, MSGID]] == ATTITUDE:
            return i + 1, 1
    return rows.shape[0], 0
