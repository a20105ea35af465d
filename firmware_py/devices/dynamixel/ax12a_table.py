"""AX-12A control table and unit conversions, as data (ROBOTIS e-manual, AX-12A, Protocol 1.0).

The driver and the sim twin both read this table, so an address is written down exactly once.
"""
from __future__ import annotations

import math
from typing import NamedTuple


class Field(NamedTuple):
    address: int
    size_bytes: int
    writable: bool
    default: int
    max_value: int  # largest value a WRITE may set; larger gives the range error bit
    min_value: int = 0  # smallest value a WRITE may set (only Punch has one: 0x20)


# name: Field(address, size, writable, default, max). EEPROM: 0..23, RAM: 24..49.
CONTROL_TABLE: dict[str, Field] = {
    "model_number": Field(0, 2, False, 12, 0xFFFF),
    "firmware_version": Field(2, 1, False, 24, 0xFF),  # varies by unit; only the twin uses this default
    "id": Field(3, 1, True, 1, 253),
    "baud_rate": Field(4, 1, True, 1, 254),
    "return_delay_time": Field(5, 1, True, 250, 254),
    "cw_angle_limit": Field(6, 2, True, 0, 1023),
    "ccw_angle_limit": Field(8, 2, True, 1023, 1023),
    "temperature_limit": Field(11, 1, True, 70, 99),
    "min_voltage_limit": Field(12, 1, True, 60, 250),
    "max_voltage_limit": Field(13, 1, True, 140, 250),
    "max_torque": Field(14, 2, True, 1023, 1023),
    "status_return_level": Field(16, 1, True, 2, 2),
    "alarm_led": Field(17, 1, True, 36, 127),
    "shutdown": Field(18, 1, True, 36, 127),
    "torque_enable": Field(24, 1, True, 0, 1),
    "led": Field(25, 1, True, 0, 1),
    "cw_compliance_margin": Field(26, 1, True, 1, 255),
    "ccw_compliance_margin": Field(27, 1, True, 1, 255),
    "cw_compliance_slope": Field(28, 1, True, 32, 254),
    "ccw_compliance_slope": Field(29, 1, True, 32, 254),
    "goal_position": Field(30, 2, True, 512, 1023),
    "moving_speed": Field(32, 2, True, 0, 1023),  # joint mode; wheel mode (CW = CCW limit = 0): 0..2047
    "torque_limit": Field(34, 2, True, 1023, 1023),
    "present_position": Field(36, 2, False, 512, 1023),
    "present_speed": Field(38, 2, False, 0, 2047),
    "present_load": Field(40, 2, False, 0, 2047),
    "present_voltage": Field(42, 1, False, 120, 255),
    "present_temperature": Field(43, 1, False, 30, 255),
    "registered": Field(44, 1, False, 0, 1),
    "moving": Field(46, 1, False, 0, 1),
    "lock": Field(47, 1, True, 0, 1),
    "punch": Field(48, 2, True, 32, 1023, 32),  # 0x20..0x3FF
}
TABLE_SIZE_BYTES = 50

AX12A_MODEL_NUMBER = 12
STATUS_RETURN_PING_ONLY, STATUS_RETURN_READ, STATUS_RETURN_ALL = 0, 1, 2

# Position: 0..1023 over 300°, centre 512, ticks grow counter-clockwise seen from the horn side.
POSITION_MAX_TICKS = 1023
POSITION_CENTRE_TICKS = 512
POSITION_SPAN_RAD = math.radians(300.0)
TICKS_PER_RAD = POSITION_MAX_TICKS / POSITION_SPAN_RAD  # ≈ 195.4 (0.293°/tick)

# Joint-mode speed unit ≈ 0.111 rpm. Moving Speed 0 means "no speed control" (as fast as it can).
SPEED_RAD_S_PER_UNIT = 0.111 * 2.0 * math.pi / 60.0
SPEED_MAX_UNITS = 1023
WHEEL_SPEED_MAX_UNITS = 2047  # wheel mode: bit 10 is the direction (set = clockwise)
DIRECTION_BIT = 1 << 10  # present speed/load: bit 10 set = clockwise
LOAD_MAX_UNITS = 1023  # ≈ 0.1 % of max torque per unit

VOLTAGE_V_PER_UNIT = 0.1

# Status-packet error byte (Protocol 1.0).
ERROR_BITS: dict[int, str] = {
    0x01: "input_voltage",
    0x02: "angle_limit",
    0x04: "overheating",
    0x08: "range",
    0x10: "checksum",
    0x20: "overload",
    0x40: "instruction",
}
# What the loop does about a flag: these stop the robot at once (the servo is cooking, the battery failing) ...
FATAL_ERROR_FLAGS: tuple[str, ...] = ("overheating", "input_voltage")
# ... and after this one the servo's alarm shutdown (the Shutdown register, default 0x24) has switched its
# torque off: it is retried, with torque switched on again first.
TORQUE_OFF_ERROR_FLAGS: tuple[str, ...] = ("overload",)
ERR_INPUT_VOLTAGE, ERR_ANGLE_LIMIT, ERR_OVERHEATING, ERR_RANGE, ERR_CHECKSUM, ERR_OVERLOAD, ERR_INSTRUCTION = (
    0x01, 0x02, 0x04, 0x08, 0x10, 0x20, 0x40)


def decode_error_bits(error_bits: int) -> tuple[str, ...]:
    return tuple(name for bit, name in ERROR_BITS.items() if error_bits & bit)


def baud_from_register(value: int) -> float:
    """Baud Rate register → bits/s (2 Mbps / (value + 1)); 1 → 1 Mbps."""
    return 2_000_000.0 / (value + 1)


def signed_from_direction_bit(raw: int) -> int:
    """Present speed/load encoding → signed units, + = counter-clockwise."""
    magnitude = raw & (DIRECTION_BIT - 1)
    return -magnitude if raw & DIRECTION_BIT else magnitude


def direction_bit_from_signed(units: int) -> int:
    magnitude = min(abs(int(units)), DIRECTION_BIT - 1)
    return magnitude | (DIRECTION_BIT if units < 0 else 0)
