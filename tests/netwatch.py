"""Which processes listen on the network: the check behind "the runner opens no port"."""
from __future__ import annotations

import contextlib
import os
import re
import threading
import time
from pathlib import Path


def listening_inodes() -> set:
    """Socket inodes in LISTEN state (TCP, v4 and v6)."""
    out = set()
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(f).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            parts = line.split()
            if len(parts) > 9 and parts[3] == "0A":
                out.add(parts[9])
    return out


def _matches(proc: Path, pattern: str, by: str) -> bool:
    if by == "cwd":
        return pattern in os.readlink(proc / "cwd")
    return pattern in (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")


def socket_inodes_of(pattern: str, by: str = "cmdline") -> dict:
    """pid -> socket inodes of the processes whose command line (or working directory, with
    ``by='cwd'``) contains ``pattern``."""
    found = {}
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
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


@contextlib.contextmanager
def watch_listeners(pattern: str, by: str = "cmdline", every: float = 0.02):
    """While the block runs, record the matching processes (``seen``: pid -> inodes) and any
    of their sockets that listen (``listeners``). Yields ``(seen, listeners)``."""
    stop, seen, listeners = threading.Event(), {}, set()

    def watch():
        while not stop.is_set():
            procs = socket_inodes_of(pattern, by)
            if procs:
                seen.update(procs)
                listen = listening_inodes()
                for inodes in procs.values():
                    listeners.update(inodes & listen)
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
