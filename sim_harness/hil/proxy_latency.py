"""What the HIL proxy adds to a transaction (for `make bench`).

Two AX-12A twins, one reached directly, one through the proxy; the real driver's read_angle (one READ and
its status packet) is timed against each in turn, interleaved, so both see the same machine load. The added
latency is the difference of the two distributions' percentiles (a transaction cannot be paired with
itself), and the proxy's own forwarding time (read → written, per chunk) is reported beside it.
"""
from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from firmware_py.devices.dynamixel import Ax12aPanAxis
from sim_harness.hil import Ax12aWatcher, SerialProxy
from sim_harness.twins import Ax12aTwin


def proxy_latency(n: int = 2000) -> dict:
    """Direct and proxied read_angle round trips (ms percentiles), the proxy's share and its forwarding time."""
    direct_ms, proxied_ms = [], []
    with tempfile.TemporaryDirectory() as tmp, Ax12aTwin() as direct_twin, Ax12aTwin() as behind_twin:
        proxy = SerialProxy("pan", behind_twin.port_path, 1_000_000, Ax12aWatcher(1, direct_twin.calibration),
                            link_path=os.path.join(tmp, "pan"))
        direct = Ax12aPanAxis(direct_twin.port_path, reply_timeout_s=0.5)
        proxied = Ax12aPanAxis(proxy.port_path, reply_timeout_s=0.5)
        try:
            direct.open()
            proxied.open()
            for _ in range(n):
                for pan, out in ((direct, direct_ms), (proxied, proxied_ms)):
                    t0 = time.perf_counter()
                    pan.read_angle()
                    out.append((time.perf_counter() - t0) * 1e3)
            forward_p99_ms = proxy.summary()["forward_p99_ms"]
        finally:
            direct.close()
            proxied.close()
            proxy.close()
    d, p = np.asarray(direct_ms), np.asarray(proxied_ms)
    return {"hil_direct_rtt_p50_ms": float(np.percentile(d, 50)), "hil_direct_rtt_p99_ms": float(np.percentile(d, 99)),
            "hil_proxied_rtt_p50_ms": float(np.percentile(p, 50)), "hil_proxied_rtt_p99_ms": float(np.percentile(p, 99)),
            "hil_proxy_added_p50_ms": float(np.percentile(p, 50) - np.percentile(d, 50)),
            "hil_proxy_added_p99_ms": float(np.percentile(p, 99) - np.percentile(d, 99)),
            "hil_proxy_forward_p99_ms": float(forward_p99_ms)}


if __name__ == "__main__":
    for k, v in proxy_latency().items():
        print(f"  {k:<28} {v:8.4f}")
