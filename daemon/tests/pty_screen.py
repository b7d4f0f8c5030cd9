#!/usr/bin/env python3
"""Runs a curses program under a pseudo-terminal and prints its screen as text.

usage: pty_screen.py COLS ROWS MAX_S PATTERN [PATTERN ...] -- COMMAND [ARG ...]

The program gets a COLS x ROWS pty (TERM=vt100); its output is fed to pyte, a VT100/xterm
emulator, until every PATTERN (a Python regular expression) matches the rendered screen or
MAX_S seconds passed. Then the program is sent SIGTERM (SIGKILL if it lingers), and the screen
is printed, one line per row, trailing blanks stripped. Exit 0 if every pattern matched, 2 if
not, 3 if the program ended before they did.
"""
import fcntl
import os
import pty
import re
import select
import signal
import struct
import sys
import termios
import time

import pyte


def main() -> int:
    sep = sys.argv.index("--")
    cols, rows, max_s = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    patterns = [re.compile(p, re.M) for p in sys.argv[4:sep]]
    cmd = sys.argv[sep + 1:]
    screen = pyte.Screen(cols, rows)
    stream = pyte.ByteStream(screen)
    pid, fd = pty.fork()
    if pid == 0:
        os.environ["TERM"] = "vt100"
        os.environ["COLUMNS"], os.environ["LINES"] = str(cols), str(rows)
        os.execvp(cmd[0], cmd)
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
    os.kill(pid, signal.SIGWINCH)

    def text() -> str:
        return "\n".join(line.rstrip() for line in screen.display)

    deadline = time.monotonic() + max_s
    status = 2
    while time.monotonic() < deadline:
        r, _, _ = select.select([fd], [], [], 0.2)
        if r:
            try:
                data = os.read(fd, 65536)
            except OSError:
                data = b""
            if not data:
                status = 3
                break
            stream.feed(data)
        if all(p.search(text()) for p in patterns):
            status = 0
            break
    try:
        os.kill(pid, signal.SIGTERM)
        for _ in range(20):
            if os.waitpid(pid, os.WNOHANG)[0]:
                break
            time.sleep(0.05)
        else:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass
    print(text())
    return status


if __name__ == "__main__":
    sys.exit(main())
