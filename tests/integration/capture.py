"""A packet capture of one TCP port on the loopback interface, from an ``AF_PACKET`` socket.

``with LoopbackCapture(port) as capture: ...`` records every IPv4 TCP segment to or
from ``port`` on ``lo`` (the kernel's packet tap, where tcpdump also reads) from the
moment the socket is bound, and :meth:`LoopbackCapture.streams` gives each direction of
each connection as one byte string, put back in sequence order. A classic BPF filter
attached to the socket keeps everything else out in the kernel, so the rest of the
machine's loopback traffic neither fills the socket's buffer nor costs a copy; the
kernel's drop counter (``PACKET_STATISTICS``) tells whether the capture is complete.

Needs ``CAP_NET_RAW`` (root): :func:`open_packet_socket` raises ``PermissionError``
otherwise, and the tests skip.
"""

from __future__ import annotations

import ctypes
import socket
import struct
import threading
from collections import defaultdict

ETH_P_IP = 0x0800
SOL_PACKET = 263
PACKET_STATISTICS = 6
SO_ATTACH_FILTER = 26
SO_RCVBUFFORCE = 33
RECEIVE_BUFFER_BYTES = 32 * 2**20
SNAP_BYTES = 262144
IPPROTO_TCP = 6

Flow = tuple[str, int, str, int]
"""(source address, source port, destination address, destination port)."""


def tcp_port_filter(port: int) -> list[tuple[int, int, int, int]]:
    """Classic BPF: accept IPv4 TCP segments (not later fragments) from or to ``port``.

    On a ``SOCK_DGRAM`` packet socket the program sees the packet from its IP header.
    Each instruction is ``(code, jump if true, jump if false, k)``.
    """
    return [
        (0x30, 0, 0, 9),  # 0: A = ip[9], the protocol
        (0x15, 0, 7, IPPROTO_TCP),  # 1: not TCP -> drop
        (0x28, 0, 0, 6),  # 2: A = ip[6:2], flags and fragment offset
        (0x45, 5, 0, 0x1FFF),  # 3: a later fragment -> drop
        (0xB1, 0, 0, 0),  # 4: X = 4 * (ip[0] & 0xf), the IP header length
        (0x48, 0, 0, 0),  # 5: A = tcp[0:2], the source port
        (0x15, 3, 0, port),  # 6: == port -> accept
        (0x48, 0, 0, 2),  # 7: A = tcp[2:2], the destination port
        (0x15, 1, 0, port),  # 8: == port -> accept
        (0x06, 0, 0, 0),  # 9: drop
        (0x06, 0, 0, SNAP_BYTES),  # 10: accept the whole packet
    ]


def open_packet_socket(port: int) -> socket.socket:
    """A packet socket on ``lo`` that receives the TCP segments of ``port`` only."""
    sock = socket.socket(socket.AF_PACKET, socket.SOCK_DGRAM, socket.htons(ETH_P_IP))
    try:
        program = tcp_port_filter(port)
        instructions = b"".join(struct.pack("HBBI", *op) for op in program)
        buffer = ctypes.create_string_buffer(instructions)
        fprog = struct.pack("HL", len(program), ctypes.addressof(buffer))
        sock.setsockopt(socket.SOL_SOCKET, SO_ATTACH_FILTER, fprog)
        sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RECEIVE_BUFFER_BYTES)
        sock.bind(("lo", ETH_P_IP))
        sock.settimeout(0.1)
        return sock
    except BaseException:
        sock.close()
        raise


def parse(packet: bytes) -> tuple[Flow, int, bytes] | None:
    """``(flow, sequence number, payload)`` of an IPv4 TCP packet, or None."""
    if len(packet) < 20 or packet[0] >> 4 != 4 or packet[9] != IPPROTO_TCP:
        return None
    ip_header = (packet[0] & 0x0F) * 4
    total = struct.unpack_from("!H", packet, 2)[0]
    tcp = packet[ip_header:total]
    if len(tcp) < 20:
        return None
    source_port, destination_port, sequence = struct.unpack_from("!HHI", tcp, 0)
    tcp_header = (tcp[12] >> 4) * 4
    flow = (
        socket.inet_ntoa(packet[12:16]),
        source_port,
        socket.inet_ntoa(packet[16:20]),
        destination_port,
    )
    return flow, sequence, bytes(tcp[tcp_header:])


class LoopbackCapture:
    """The TCP segments of one port on ``lo``, captured by a thread (module docstring)."""

    def __init__(self, port: int) -> None:
        self.port = port
        self._sock = open_packet_socket(port)
        self._segments: dict[Flow, dict[int, bytes]] = defaultdict(dict)
        self._first: dict[Flow, int] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="capture", daemon=True)
        self.packets = 0
        self.drops = 0

    def _record(self, packet: bytes) -> None:
        parsed = parse(packet)
        if parsed is None:
            return
        flow, sequence, payload = parsed
        with self._lock:
            self.packets += 1
            first = self._first.setdefault(flow, sequence)
            if payload:
                offset = (sequence - first) % 2**32  # relative, so a wrap is harmless
                if len(payload) > len(self._segments[flow].get(offset, b"")):
                    self._segments[flow][offset] = payload

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._record(self._sock.recv(SNAP_BYTES))
            except TimeoutError:
                continue
            except OSError:
                return

    def __enter__(self) -> LoopbackCapture:
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop capturing: read what is still queued, then the kernel's drop count."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._sock.setblocking(False)
        while True:
            try:
                self._record(self._sock.recv(SNAP_BYTES))
            except (BlockingIOError, InterruptedError):
                break
        stats = self._sock.getsockopt(SOL_PACKET, PACKET_STATISTICS, 8)
        self.drops = struct.unpack("II", stats)[1]
        self._sock.close()

    def __exit__(self, *_) -> None:
        self.stop()

    def streams(self) -> dict[Flow, bytes]:
        """Each direction of each connection: its payload bytes in sequence order.

        A retransmitted or overlapping segment is counted once; a gap (a segment the
        capture never saw) is left out.
        """
        with self._lock:
            result = {}
            for flow, segments in self._segments.items():
                data, end = bytearray(), 0
                for offset in sorted(segments):
                    payload = segments[offset]
                    if offset + len(payload) > end:
                        data += payload[max(0, end - offset) :]
                        end = offset + len(payload)
                result[flow] = bytes(data)
            return result

    def contains(self, needle: bytes) -> list[Flow]:
        """The directions whose stream holds ``needle``."""
        return [flow for flow, data in self.streams().items() if needle in data]
