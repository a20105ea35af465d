"""What the daemon does once, before its first tick: the devices' self-check, the localisation worker started
(warmed up), and readying the process."""
from __future__ import annotations

import gc
import os
import sys
from typing import TYPE_CHECKING

from firmware_py.config import Config
from firmware_py.daemon.memory import lock_memory

if TYPE_CHECKING:
    from firmware_py.daemon.links import Devices
    from firmware_py.daemon.seams import EventLog, Localizer


def self_check(devices: Devices, log: EventLog) -> None:
    """Connect every device, switch the pan's torque on, and log what they report."""
    devices.open_all()
    devices.pan.torque(True)
    errors = devices.joints.get_errors()
    if errors:
        log.warning("joint_bus_errors_at_startup", error_bits=errors)
    status = devices.pan.read_status()
    log.info("self_check", pan_angle_rad=status.angle_rad, pan_voltage_v=status.voltage_v,
             pan_temperature_c=status.temperature_c, joint_bus_errors=errors)


def start_localisation(localizer: Localizer, log: EventLog) -> None:
    """Start the localiser (the worker's thread; inline, its warm-up on this thread): the first detection's
    one-time costs (the detector's buffers and threads, OpenCV's and numpy's first calls: 80 ms in a soak's
    first fix) are paid here, before the loop's deadline counts."""
    localizer.start()
    log.info("localisation_started", worker=type(localizer).__name__,
             placement=getattr(localizer, "placement", "") or "the loop's thread")


def place_loop_thread(cpus: list[int], log: EventLog) -> None:
    """Pin the loop's thread to `rates.loop_cpus` (none: anywhere). Last in start-up: threads started before
    (the camera's, the recorder's, the localisation worker) keep their own cores."""
    if not cpus:
        return
    try:
        os.sched_setaffinity(0, set(cpus))  # 0: the calling thread (Linux)
        log.info("loop_pinned", cpus=sorted(os.sched_getaffinity(0)))
    except (OSError, ValueError, AttributeError) as exc:  # e.g. a 2-core board and a 4-core config: run unpinned
        log.warning("loop_not_pinned", cpus=cpus, reason=str(exc))


def ready_process(cfg: Config, log: EventLog) -> None:
    # Everything built so far lives for the whole run: move it out of the cyclic collector's reach. A full
    # collection walks every tracked object — measured 19 ms in the harness's process (71k objects),
    # 0.3 ms once they are frozen — and would land inside a tick whenever Python decides to run one.
    gc.collect()
    gc.freeze()
    # the localisation worker's Python (the pose solve) holds the GIL in slices of this interval; a tick that
    # wants it back waits up to one slice (docs/performance.md, "The GIL")
    sys.setswitchinterval(cfg.rates.gil_switch_ms * 1e-3)
    place_loop_thread(cfg.rates.loop_cpus, log)
    if cfg.rates.lock_memory:
        why_not = lock_memory()
        if why_not:
            log.warning("memory_not_locked", reason=why_not)
        else:
            log.info("memory_locked")
