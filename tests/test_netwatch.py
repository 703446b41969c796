"""The port watcher itself: it must see a listener, its address, and tell reachable from not."""
from __future__ import annotations

import subprocess
import sys

import pytest
from netwatch import watch_listeners

LISTEN = "import socket, time; s = socket.socket(); s.bind(({host!r}, 0)); s.listen(); time.sleep(1.5)"


@pytest.mark.parametrize("host,reachable", [("0.0.0.0", True), ("127.0.0.1", False)])
def test_watcher_reports_address_and_reachability(tmp_path, host, reachable):
    with watch_listeners(str(tmp_path), by="cwd") as (seen, listeners):
        subprocess.run([sys.executable, "-c", LISTEN.format(host=host)], cwd=tmp_path, check=True)
    assert seen and len(listeners) == 1, listeners
    x = next(iter(listeners))
    assert x.address == host and x.port > 0 and x.host_namespace
    # a machine with only a loopback interface has nothing reachable at all
    assert x.reachable == (reachable and set(x.interfaces) != {"lo"})
