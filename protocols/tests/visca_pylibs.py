#!/usr/bin/env python3
"""Drive two independent VISCA clients from PyPI against a scripted fake camera and record
what they send and how they read the replies (protocols/tests/visca_pylibs.rs).

  visca_pylibs.py CASES.json  ->  JSON on stdout

CASES.json: {"control_ack": hex, "cases": [{"lib", "method", "args", "replies": [hex...]}]}.
The fake camera answers every request of a case with the case's replies, in order. The reply
bytes come from the Rust side (podd's encoder); for VISCA over IP they are whole datagrams of
which the camera only overwrites the sequence number (bytes 4-7) with the request's, as a
camera does. Control datagrams (RESET) are answered with `control_ack`.

* visca-over-ip (Camera): the real constructor runs (RESET, then IF_Clear) against a UDP
  camera on 127.0.0.2:PORT. Its 0.1 s socket timeouts are raised to 2 s (only how long it
  waits, not what it sends) so that a loaded machine causes no retries.
* pyvisca (PTZ): over a pty; the camera answers inquiries only (pyvisca reads nothing after a
  command, and flushes its input before each inquiry).
"""

import json
import os
import socket
import sys
import threading
import time


def hexs(b):
    return b.hex(" ").upper()


class UdpCamera(threading.Thread):
    def __init__(self, port, control_ack):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.2", port))
        self.control_ack = control_ack
        self.replies = []
        self.received = []

    def run(self):
        while True:
            data, peer = self.sock.recvfrom(64)
            self.received.append(data)
            seq = data[4:8]
            if data[:2] == b"\x02\x00":
                outs = [self.control_ack]
            else:
                outs = self.replies
            for r in outs:
                self.sock.sendto(r[:4] + seq + r[8:], peer)


def run_visca_over_ip(cases, control_ack):
    import visca_over_ip.camera as vc

    class SlowSocket(socket.socket):
        def settimeout(self, t):
            super().settimeout(None if t is None else max(t, 2.0))

    class Shim:
        pass

    shim = Shim()
    shim.__dict__.update(socket.__dict__)
    shim.socket = SlowSocket
    vc.socket = shim

    # A free port: the client binds its inquiry socket to the camera's port on 0.0.0.0.
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    cam_dev = UdpCamera(port, control_ack)
    cam_dev.start()
    out = []
    for c in cases:
        cam_dev.replies = [bytes.fromhex(r) for r in c["replies"]]
        before = len(cam_dev.received)
        result = None
        try:
            if c["method"] == "__init__":
                cam = vc.Camera("127.0.0.2", port)
                cam.num_retries = 1
            else:
                result = getattr(cam, c["method"])(*c["args"])
                if isinstance(result, bytes):
                    result = hexs(result)
        except Exception as e:  # the client's own exception types are the result
            result = {
                "exception": type(e).__name__,
                "status_code": getattr(e, "status_code", None),
                "description": getattr(e, "description", str(e)),
            }
        time.sleep(0.05)
        out.append({"method": c["method"], "args": c["args"], "result": result,
                    "sent": [hexs(d) for d in cam_dev.received[before:]]})
    return out


class PtyCamera(threading.Thread):
    def __init__(self, master):
        super().__init__(daemon=True)
        self.master = master
        self.replies = []
        self.received = []

    def run(self):
        buf = b""
        while True:
            buf += os.read(self.master, 64)
            while b"\xff" in buf:
                p, buf = buf.split(b"\xff", 1)
                p += b"\xff"
                self.received.append(p)
                if len(p) > 1 and p[1] == 0x09:
                    for r in self.replies:
                        os.write(self.master, r)


def run_pyvisca(cases):
    from pyvisca.visca import PTZ

    master, slave = os.openpty()
    dev = PtyCamera(master)
    dev.start()
    ptz = PTZ(output=os.ttyname(slave))
    out = []
    for c in cases:
        dev.replies = [bytes.fromhex(r) for r in c["replies"]]
        before = len(dev.received)
        result = getattr(ptz, c["method"])(*c["args"])
        # Commands are fire-and-forget: wait until the camera has read the bytes.
        deadline = time.monotonic() + 10
        while len(dev.received) == before and time.monotonic() < deadline:
            time.sleep(0.005)
        out.append({"method": c["method"], "args": c["args"], "result": result,
                    "sent": [hexs(d) for d in dev.received[before:]]})
    return out


def main():
    spec = json.load(open(sys.argv[1]))
    control_ack = bytes.fromhex(spec["control_ack"])
    by_lib = {"visca_over_ip": [], "pyvisca": []}
    for c in spec["cases"]:
        by_lib[c["lib"]].append(c)
    out = {
        "visca_over_ip": run_visca_over_ip(by_lib["visca_over_ip"], control_ack),
        "pyvisca": run_pyvisca(by_lib["pyvisca"]),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
