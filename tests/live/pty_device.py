"""A simulated serial device on a real pseudo-terminal, shared by the serial tests (tests/live, tests/server,
tests/cli): the device writes to the master side; readers open the slave through ``link``, a symlink that
plays the device path (``/dev/serial/by-id/…``). Unplugging closes both ends and removes the path;
replugging is a new ``Pty`` on the same link."""

from __future__ import annotations

import os
import pty
import tty
from pathlib import Path


class Pty:
    """A pseudo-terminal whose slave is reachable at ``link`` (a symlink, replaced atomically)."""

    def __init__(self, link: Path) -> None:
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)  # no echo, no CR/NL translation before pyserial configures the port
        tmp = link.with_name(link.name + ".new")
        os.symlink(os.ttyname(self.slave), tmp)
        os.replace(tmp, link)
        self.link = link

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self.master, view):]

    def unplug(self) -> None:
        """The device goes: both ends closed, the path removed."""
        os.unlink(self.link)
        os.close(self.master)
        os.close(self.slave)
