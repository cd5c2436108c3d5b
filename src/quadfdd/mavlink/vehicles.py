"""Several vehicles of one MAVLink link: each system id with its own `Link` and `SampleAssembler`.

`Vehicles` stands where a stream of one vehicle has its `Link` and its `SampleAssembler`: the stream's
receiving loop asks it to `admit` each message and to `add` the admitted ones, and it routes each by
its sender's system id to that vehicle's pair, so that every vehicle is followed exactly as it would be
alone on the link (its sequence numbers, its autopilot component, its clock, its motor lag). `add`
returns ``(system, sample)``. The vehicles are the system ids given, or with ``"all"`` every system
whose HEARTBEAT is an autopilot's, from that HEARTBEAT on. Packets of other systems, undecodable
bytes (no sender can be trusted) and, with ``"all"``, packets of a system before its autopilot's
HEARTBEAT are counted here.

Where numba is installed the links of every vehicle are kept in arrays and admitted by one compiled call a
datagram (`quadfdd.mavlink.fleet_links`); the `Link` objects are the reference, and the path without numba.
"""

from __future__ import annotations

import copy
from collections import Counter

from quadfdd.core.errors import QuadfddError
from quadfdd.mavlink.link import Link
from quadfdd.mavlink.systems import heartbeat_is_autopilot


class Vehicles:
    """The vehicles of one link, each with its own `Link` and `SampleAssembler`.

    Parameters
    ----------
    systems : collection of int, or "all"
        The vehicles' system ids; ``"all"``: every system whose autopilot sends a HEARTBEAT.
    assembler : SampleAssembler
        What a vehicle's assembler starts as: each vehicle has its own copy.
    compiled : bool or None
        Keep the links in arrays, admitted by compiled code (`quadfdd.mavlink.fleet_links`); None: where
        numba is installed. False: a `Link` object per vehicle (the reference).

    Attributes
    ----------
    links, assemblers : dict int -> Link, SampleAssembler
        Per vehicle, in the order they were first heard (given systems: the order given).
    counts : collections.Counter
        ``undecodable`` packets, ``before_vehicle`` (a system's packets before its autopilot's HEARTBEAT).
    other_systems : collections.Counter
        Packets of systems not watched, by system id.
    """

    def __init__(self, systems, assembler, compiled=None):
        if systems != "all":
            systems = list(dict.fromkeys(systems))
            bad = [s for s in systems if not (isinstance(s, int) and 1 <= s <= 255)]
            if bad or not systems:
                raise QuadfddError(f"MAVLink system ids are 1..255: {bad or 'none given'}")
        self.wanted = None if systems == "all" else set(systems)
        self.prototype = assembler
        self.links: dict = {}
        self.assemblers: dict = {}
        self._adders: dict = {}
        self._counts = Counter()
        self._other_systems = Counter()
        self._current = None
        self.arrays = _link_arrays(systems == "all") if compiled is not False else None
        if compiled and self.arrays is None:
            raise QuadfddError("the compiled links need numba: pip install 'quadfdd[speed]'")
        self.assembly = _assembly_arrays(assembler, self.arrays) if self.arrays is not None else None
        self._rows_for = self._rows = None  # the rows built for the last list of messages without its own
        self._values_for = self._values = None  # the same for their values (the compiled assembly's)
        self._wanted_for, self._wanted_all = (), False  # the last types wanted, and whether they are all assembled
        for system in systems if systems != "all" else ():
            if self.arrays is not None:
                self.arrays.watch(system)
            self._watch(system)

    def _watch(self, system: int) -> None:
        if self.arrays is not None:
            from quadfdd.mavlink.fleet_links import ArrayLink

            self.links[system] = ArrayLink(self.arrays, system)
        else:
            self.links[system] = Link(system)
        if self.assembly is not None:
            from quadfdd.mavlink.fleet_assembly import ArrayAssembler

            self.assemblers[system] = ArrayAssembler(self.assembly, system)
        else:
            self.assemblers[system] = copy.deepcopy(self.prototype)
        self._adders[system] = self.assemblers[system].add_type  # per vehicle, its assembler's `add_type`

    @property
    def counts(self) -> Counter:
        """``undecodable`` packets, ``before_vehicle``."""
        return self._counts if self.arrays is None else self.arrays.counts()

    @property
    def other_systems(self) -> Counter:
        """Packets of systems not watched, by system id."""
        return self._other_systems if self.arrays is None else self.arrays.other_systems()

    @property
    def system(self):
        """The vehicle of the last admitted message (None before one)."""
        return self._current

    def admit(self, msg, now=None, address=None) -> bool:
        """True when `msg` is a new packet of a watched vehicle's autopilot (`Link.admit` of its system
        with `now` and `address`)."""
        if self.arrays is not None:
            return self.feed_from((msg,), 0, now, address, ())[0] == 0
        self._current = None
        system = msg.get_srcSystem() if msg.get_type() != "BAD_DATA" else None
        link = self.links.get(system)
        if link is None:
            if system is None:
                self._counts["undecodable"] += 1
                return False
            if self.wanted is not None:
                self._other_systems[system] += 1
                return False
            if msg.get_type() != "HEARTBEAT" or not heartbeat_is_autopilot(msg.type, msg.autopilot):
                self._counts["before_vehicle"] += 1
                return False
            self._watch(system)
            link = self.links[system]
        if not link.admit(msg, now, address):
            return False
        self._current = system
        return True

    def add(self, msg):
        """``(system, sample)`` when the admitted `msg` completes a sample of its vehicle, else None."""
        sample = self.assemblers[self._current].add(msg)
        return None if sample is None else (self._current, sample)

    def feed(self, msg, now=None, address=None, wanted=None):
        """`admit` and then, for a message of a type in `wanted` (None: any), `add`, routed once: what `add`
        returns, or None for a message not admitted."""
        return self.feed_from((msg,), 0, now, address, wanted)[1]

    def feed_from(self, messages, start: int, now=None, address=None, wanted=None):
        """`feed` of ``messages[start:]`` (one datagram's, received at `now` from `address`) up to the first
        that completes a sample: ``(its index, (system, sample))``, or ``(len(messages), None)`` when none
        does. One call a datagram: its messages, mostly of one sender, routed in one loop."""
        if self.arrays is not None:
            return self._feed_arrays(messages, start, now, address, wanted)
        links, assemblers = self.links, self.assemblers
        last = link = assembler = None  # the sender of the message before, and its pair
        for i in range(start, len(messages)):
            msg = messages[i]
            kind = msg.get_type()
            system = msg.get_srcSystem() if kind != "BAD_DATA" else None
            if system == last and link is not None:
                admitted = link.admit_type(msg, kind, now, address)
            else:
                last, link = system, links.get(system)
                if link is None:  # not a watched vehicle yet: counted, or watched from its autopilot's HEARTBEAT on
                    admitted = self.admit(msg, now, address)
                    link = links.get(system)
                else:
                    admitted = link.admit_type(msg, kind, now, address)
                assembler = assemblers.get(system)
            if not admitted:
                self._current = None
                continue
            self._current = system
            if wanted is not None and kind not in wanted:
                continue
            sample = assembler.add_type(msg, kind)
            if sample is not None:
                return i, (system, sample)
        return len(messages), None

    def _feed_arrays(self, messages, start, now, address, wanted):
        """`feed_from` with the links in arrays: the link of the datagram's rows in one compiled call up to each
        ATTITUDE it admits, then the assembly of the messages admitted. `wanted` ``()``: the links alone
        (`admit`: ``(0, None)`` when the message was admitted, else ``(1, None)``)."""
        rows = getattr(messages, "rows", None)
        if rows is None:
            if messages is not self._rows_for:
                from quadfdd.mavlink.fleet_links import rows_of

                self._rows_for, self._rows = messages, rows_of(messages)
            rows = self._rows
        if self.assembly is not None and wanted != () and self._assembles_all(wanted):
            return self._feed_compiled(messages, rows, start, now, address)
        arrays, meta, size, i = self.arrays, self.arrays.meta, len(messages), start
        adders = self._adders
        while i < size:
            stop, admitted = arrays.admit(rows, i, now, address)
            if meta[4]:  # vehicles heard for the first time (`links_compiled.N_NEW`)
                for system in arrays.take_new():
                    self._watch(system)
            self._current = admitted[-1] or None
            if wanted == ():
                return (0 if admitted[-1] else 1), None
            j = i
            for system in admitted:
                if system:
                    msg = messages[j]
                    kind = msg.get_type()
                    if wanted is None or kind in wanted:
                        sample = adders[system](msg, kind)
                        if sample is not None:
                            self._current = system
                            return j, (system, sample)
                j += 1
            i = stop
        return size, None

    def _assembles_all(self, wanted) -> bool:
        """Whether the messages of the types `wanted` (None: any) include every type the assembly reads."""
        if wanted is not self._wanted_for:
            from quadfdd.mavlink.roles import ROLE_DECODERS

            self._wanted_for, self._wanted_all = wanted, wanted is None or set(ROLE_DECODERS) <= set(wanted)
        return self._wanted_all

    def _feed_compiled(self, messages, rows, start, now, address):
        """`_feed_arrays` with the assembly compiled too: the links and the assembly of the datagram's rows in one
        call up to each sample (`quadfdd.mavlink.fleet_assembly.AssemblyArrays.feed`)."""
        values = None
        if getattr(messages, "buf", None) is None:  # decoded without its bytes: the values from the messages
            if messages is not self._values_for:
                from quadfdd.mavlink.fleet_assembly import values_of

                self._values_for, self._values = messages, values_of(messages)
            values = self._values
        arrays = self.arrays
        slot = arrays.slots.get(address)
        if slot is None:  # a new address: its column of the links' `hits`
            slot = arrays.slot_of(address)
            self.assembly.refresh()
        try:
            i, got = self.assembly.feed(messages, rows, values, start, _NAN if now is None else now, slot)
        finally:  # also when a vehicle's first HEARTBEAT refused it: it was heard
            if arrays.meta[4]:  # vehicles heard for the first time (`links_compiled.N_NEW`)
                for system in arrays.take_new():
                    self._watch(system)
        if type(got) is tuple:
            self._current = got[0]
            return i, got
        self._current = got or None
        return i, None

    def summary(self) -> dict:
        """What the link carried besides the vehicles (JSON-able counts)."""
        return {"vehicles": list(self.links), "undecodable": self.counts["undecodable"],
                "before_vehicle": self.counts["before_vehicle"],
                "other_systems": {str(k): v for k, v in sorted(self.other_systems.items())}}


_NAN = float("nan")


def _link_arrays(every: bool):
    """`quadfdd.mavlink.fleet_links.LinkArrays` of the light decoder's dialect; None without numba."""
    try:
        from quadfdd.mavlink.fleet_links import LinkArrays
    except ImportError:
        return None
    from quadfdd.mavlink.receive import decoder
    from quadfdd.mavlink.roles import MESSAGES

    return LinkArrays(every, decoder(MESSAGES))


def _assembly_arrays(assembler, links):
    """`quadfdd.mavlink.fleet_assembly.AssemblyArrays` of copies of `assembler` beside the compiled `links`; None
    when its assembly is not one the compiled code does (`SampleAssembler.compiles`)."""
    from quadfdd.mavlink.fleet_assembly import AssemblyArrays
    from quadfdd.mavlink.receive import decoder
    from quadfdd.mavlink.roles import MESSAGES

    compiles = getattr(assembler, "compiles", None)
    return AssemblyArrays(assembler, links, decoder(MESSAGES)) if compiles is not None and compiles() else None


def vehicle_stream(stream, system: int):
    """The stream `stream` (of `Vehicles`) as seen by one vehicle: its `summary`, `missing`, `rate_hz`
    and what is sent to it are that vehicle's (the connection is shared)."""
    vehicles = stream.link
    view = copy.copy(stream)
    view.link, view.assembler = vehicles.links[system], vehicles.assemblers[system]
    return view
