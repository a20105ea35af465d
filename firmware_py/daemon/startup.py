"""What the daemon does once, before its first tick: the devices' self-check and readying the process."""
from __future__ import annotations

import gc

from firmware_py.config import Config
from firmware_py.daemon.memory import lock_memory


def self_check(devices, log) -> None:
    """Connect every device, switch the pan's torque on, and log what they report."""
    devices.open_all()
    devices.pan.torque(True)
    errors = devices.joints.get_errors()
    if errors:
        log.warning("joint_bus_errors_at_startup", error_bits=errors)
    status = devices.pan.read_status()
    log.info("self_check", pan_angle_rad=status.angle_rad, pan_voltage_v=status.voltage_v,
             pan_temperature_c=status.temperature_c, joint_bus_errors=errors)


def ready_process(cfg: Config, log) -> None:
    # Everything built so far lives for the whole run: move it out of the cyclic collector's reach. A full
    # collection walks every tracked object — measured 19 ms in the harness's process (71k objects),
    # 0.3 ms once they are frozen — and would land inside a tick whenever Python decides to run one.
    gc.collect()
    gc.freeze()
    if cfg.rates.lock_memory:
        why_not = lock_memory()
        if why_not:
            log.warning("memory_not_locked", reason=why_not)
        else:
            log.info("memory_locked")
