"""Hardware in the loop: `sim_harness run --hil pan=PORT[,joints=PORT]` (docs/harness.md)."""
from __future__ import annotations

from sim_harness.twins.ax12a_wire import Ax12aWatcher
from sim_harness.twins.maestro_wire import MaestroWatcher

from .proxy import SerialProxy

HIL_DEVICES = ("pan", "joints")


class HilSpecError(ValueError):
    """A bad --hil spec: the message is the one line the user sees."""


def parse_hil_spec(text: str) -> dict[str, str]:
    """'pan=/dev/ttyUSB0,joints=/dev/ttyACM0' → {'pan': '/dev/ttyUSB0', 'joints': '/dev/ttyACM0'}."""
    out: dict[str, str] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        device, sep, port = part.partition("=")
        if not sep or not port:
            raise HilSpecError(f"--hil: {part!r}: expected DEVICE=PORT, e.g. pan=/dev/ttyUSB0")
        if device not in HIL_DEVICES:
            raise HilSpecError(f"--hil: {part!r}: unknown device {device!r} (accepted: {', '.join(HIL_DEVICES)})")
        if device in out:
            raise HilSpecError(f"--hil: {device} given twice")
        out[device] = port
    if not out:
        raise HilSpecError("--hil: expected pan=PORT[,joints=PORT]")
    return out


__all__ = ["HIL_DEVICES", "Ax12aWatcher", "HilSpecError", "MaestroWatcher", "SerialProxy", "parse_hil_spec"]
