"""Which processes listen on the network, on which addresses, and whether anything outside the
machine could reach them: the check behind "the runner opens no reachable port"."""
from __future__ import annotations

import contextlib
import dataclasses
import ipaddress
import os
import re
import socket
import struct
import threading
import time
from pathlib import Path

LISTEN = "0A"


def _address(hex_addr: str, v6: bool) -> str:
    """/proc/net/tcp's little-endian hex address as text (``0100007F`` -> ``127.0.0.1``)."""
    raw = bytes.fromhex(hex_addr)
    if not v6:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    # four host-order 32-bit words
    return socket.inet_ntop(socket.AF_INET6, b"".join(struct.pack(">I", w) for w in struct.unpack("<4I", raw)))


def _listen_table(net_dir: Path) -> dict:
    """inode -> (address, port) of the TCP sockets in LISTEN state in one network namespace
    (``/proc/net`` is the reader's, ``/proc/PID/net`` the process's own)."""
    out = {}
    for name, v6 in (("tcp", False), ("tcp6", True)):
        try:
            lines = (net_dir / name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            parts = line.split()
            if len(parts) > 9 and parts[3] == LISTEN:
                addr, port = parts[1].split(":")
                out[parts[9]] = (_address(addr, v6), int(port, 16))
    return out


def listening_inodes() -> set:
    """Socket inodes in LISTEN state (TCP, v4 and v6) in this process's network namespace."""
    return set(_listen_table(Path("/proc/net")))


def interfaces(pid: int | str = "self") -> list:
    """Network interfaces of the namespace ``pid`` lives in (``/proc/PID/net/dev``)."""
    try:
        lines = Path(f"/proc/{pid}/net/dev").read_text().splitlines()[2:]
    except OSError:
        return []
    return [ln.split(":", 1)[0].strip() for ln in lines if ":" in ln]


def net_namespace(pid: int | str = "self") -> str:
    try:
        return os.readlink(f"/proc/{pid}/ns/net")
    except OSError:
        return ""


@dataclasses.dataclass(frozen=True)
class Listener:
    """One listening socket of a watched process, seen from that process's own namespace."""

    pid: int
    address: str
    port: int
    namespace: str        # e.g. 'net:[4026532174]'
    host_namespace: bool  # the namespace the watcher (and the machine's interfaces) live in
    interfaces: tuple     # of that namespace

    @property
    def loopback_only(self) -> bool:
        """Bound to a loopback address, or in a namespace with no interface but ``lo``."""
        if ipaddress.ip_address(self.address.split("%")[0]).is_loopback:
            return True
        return set(self.interfaces) <= {"lo"}

    @property
    def reachable(self) -> bool:
        """Could a peer outside this machine connect to it?"""
        return not self.loopback_only

    def __str__(self):
        where = "host namespace" if self.host_namespace else f"private {self.namespace}"
        return f"pid {self.pid} {self.address}:{self.port} ({where}, interfaces {','.join(self.interfaces)})"


def _matches(proc: Path, pattern: str, by: str) -> bool:
    if by == "cwd":
        return pattern in os.readlink(proc / "cwd")
    return pattern in (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")


def socket_inodes_of(pattern: str, by: str = "cmdline") -> dict:
    """pid -> socket inodes of the processes whose command line (or working directory, with
    ``by='cwd'``) contains ``pattern``."""
    found = {}
    for p in Path("/proc").iterdir():
        if not p.name.isdigit() or int(p.name) == os.getpid():
            continue
        try:
            if not _matches(p, pattern, by):
                continue
            inodes = set()
            for fd in (p / "fd").iterdir():
                m = re.match(r"socket:\[(\d+)\]", os.readlink(fd))
                if m:
                    inodes.add(m.group(1))
            found[int(p.name)] = inodes
        except OSError:
            continue
    return found


def listeners_of(procs: dict) -> set:
    """The listening sockets among ``procs`` (pid -> socket inodes), each read in the network
    namespace of its own process: a socket bound to 0.0.0.0 in a private namespace that has only
    ``lo`` is as unreachable as one bound to 127.0.0.1."""
    host = net_namespace()
    out = set()
    for pid, inodes in procs.items():
        # the namespace first: a process that exits meanwhile leaves no half-known record
        ns, ifs = net_namespace(pid), tuple(interfaces(pid))
        if not ns or not ifs:
            continue
        table = _listen_table(Path(f"/proc/{pid}/net"))
        for ino in inodes & set(table):
            addr, port = table[ino]
            out.add(Listener(pid, addr, port, ns, ns == host, ifs))
    return out


@contextlib.contextmanager
def watch_listeners(pattern: str, by: str = "cmdline", every: float = 0.02):
    """While the block runs, record the matching processes (``seen``: pid -> inodes) and every
    listening socket of theirs (``listeners``: ``Listener`` objects with address, port and
    namespace). Yields ``(seen, listeners)``."""
    stop, seen, listeners = threading.Event(), {}, set()

    def watch():
        while not stop.is_set():
            procs = socket_inodes_of(pattern, by)
            if procs:
                seen.update(procs)
                listeners.update(listeners_of(procs))
            time.sleep(every)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    try:
        yield seen, listeners
    finally:
        stop.set()
        t.join()


def _addr(hexaddr: str) -> str:
    """``/proc/net/tcp`` notation (little-endian hex) as an IP address."""
    import ipaddress

    raw = bytes.fromhex(hexaddr)
    if len(raw) == 4:
        return str(ipaddress.IPv4Address(raw[::-1]))
    words = [raw[i:i + 4][::-1] for i in range(0, 16, 4)]
    return str(ipaddress.IPv6Address(b"".join(words)))


def listening_addresses() -> dict:
    """Socket inode -> (address, port) of every TCP socket in LISTEN state (v4 and v6)."""
    out = {}
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(f).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            parts = line.split()
            if len(parts) > 9 and parts[3] == "0A":
                host, port = parts[1].split(":")
                out[parts[9]] = (_addr(host), int(port, 16))
    return out


def is_loopback(address: str) -> bool:
    import ipaddress

    ip = ipaddress.ip_address(address)
    return ip.is_loopback or (getattr(ip, "ipv4_mapped", None) is not None and ip.ipv4_mapped.is_loopback)


def socket_inodes_of_pid(pid: int) -> set:
    """Socket inodes held by the process ``pid``."""
    out = set()
    try:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            m = re.match(r"socket:\[(\d+)\]", os.readlink(fd))
            if m:
                out.add(m.group(1))
    except OSError:
        pass
    return out
