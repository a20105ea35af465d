"""AX-12A twin: Dynamixel Protocol 1.0 on a pty, backed by the control table in firmware_py.

The packets are framed by twins/ax12a_wire.py (FF FF id length instruction params… checksum), which the HIL
proxy's watcher reads the wire with too. The twin answers from its own thread, because the SDK blocks waiting for the status packet.

Simulator side (thread-safe): goal_angle_rad / moving_speed_rad_s / torque_enabled to apply, and
set_present(...) to feed back the simulated state. Angles are in the head frame through the twin's own
PanCalibration, i.e. how the simulated servo is *mounted*; the driver's calibration must match it.

Fault hooks, plain attributes the harness may flip at any time:
    fault_error_bits  OR-ed into every status packet (e.g. ERR_OVERLOAD)
    drop_replies      process instructions but send no status packets (the driver times out)
    corrupt_replies   send status packets with a wrong checksum
    corrupt_rx_rate   (PtyTwin) flip a random bit of each received byte with this probability, seeded
    reply_delay_s     (PtyTwin) each status packet leaves this late (a USB adapter's latency timer), without
                      holding up the instructions that follow
and unplug() / replug() (pty hung up, and back behind the same link_path).

As the e-Manual has it: an alarm shutdown (error bits in Shutdown, address 18) sets Torque Limit (34) to 0,
so the servo is limp with Torque Enable still 1 until Torque Limit is written again; ACTION with nothing
registered is an instruction error; wheel mode (CW = CCW angle limit = 0) takes moving speeds 0..2047;
Punch takes 0x20..0x3FF.

`moves_itself=True` makes the twin a servo on its own (no simulator feeding set_present): the present
position moves towards the goal at the moving speed (the no-load speed when 0) while torque is active. It
stands in for a real servo behind the HIL proxy and for `check --exercise`.
"""
from __future__ import annotations

import math
import time

from firmware_py.devices.dynamixel import ax12a_table as ax
from firmware_py.devices.dynamixel.pan_mount import PanCalibration

from .ax12a_wire import (
    BROADCAST_ID,
    INST_ACTION,
    INST_PING,
    INST_READ,
    INST_REG_WRITE,
    INST_RESET,
    INST_SYNC_WRITE,
    INST_WRITE,
    Protocol1Framer,
    checksum,
)
from .pty_twin import PtyTwin

T = ax.CONTROL_TABLE
NO_LOAD_SPEED_RAD_S = 59.0 * 2.0 * math.pi / 60.0  # e-Manual: 59 rpm at 12 V


class Ax12aTwin(PtyTwin):
    def __init__(self, *, servo_id: int = 1, calibration: PanCalibration | None = None,
                 check_baud: bool = True, link_path: str | None = None, moves_itself: bool = False):
        super().__init__(f"ax12a-{servo_id}", link_path=link_path)
        self.calibration = calibration or PanCalibration()
        self.check_baud = check_baud  # ignore bytes sent at a baud other than the Baud Rate register's
        self.memory = bytearray(ax.TABLE_SIZE_BYTES)
        self._reset_memory()
        self._set("id", servo_id)
        self._registered: tuple[int, bytes] | None = None  # REG_WRITE waiting for ACTION
        self.framer = Protocol1Framer()
        self._reply_id = servo_id
        self.instructions_received = 0
        self.fault_error_bits = 0
        self.drop_replies = False
        self.corrupt_replies = False
        self.moves_itself = moves_itself
        self._motion_t = time.monotonic()
        self.start()

    # ------------------------------------------------------------------------------------- simulator side
    @property
    def servo_id(self) -> int:
        return self.register("id")

    def register(self, name: str) -> int:
        with self._lock:
            field = T[name]
            return int.from_bytes(self.memory[field.address:field.address + field.size_bytes], "little")

    def set_register(self, name: str, value: int) -> None:
        with self._lock:
            self._set(name, value)

    @property
    def goal_ticks(self) -> int:
        """Goal position as the servo acts on it: clamped to its CW/CCW angle limits."""
        with self._lock:
            cw, ccw = self.register("cw_angle_limit"), self.register("ccw_angle_limit")
            return min(max(self.register("goal_position"), cw), ccw)

    @property
    def goal_angle_rad(self) -> float:
        return self.calibration.ticks_to_angle(self.goal_ticks)

    @property
    def moving_speed_rad_s(self) -> float | None:
        """Speed limit the servo applies; None = unlimited (register 0), i.e. as fast as the motor can."""
        units = self.register("moving_speed")
        return None if units == 0 else units * ax.SPEED_RAD_S_PER_UNIT

    @property
    def torque_enabled(self) -> bool:
        return self.register("torque_enable") == 1

    @property
    def torque_active(self) -> bool:
        """The servo holds its goal: torque enabled and a non-zero Torque Limit (an alarm shutdown zeroes it)."""
        return self.torque_enabled and self.register("torque_limit") > 0

    @property
    def angle_limits_rad(self) -> tuple[float, float]:
        ends = sorted(self.calibration.ticks_to_angle(self.register(f)) for f in ("cw_angle_limit", "ccw_angle_limit"))
        return ends[0], ends[1]

    def set_present(self, angle_rad: float, *, speed_rad_s: float = 0.0, load: float = 0.0,
                    voltage_v: float | None = None, temperature_c: float | None = None) -> None:
        """Feed the simulated state back; load is a fraction of max torque, all in the head frame."""
        d = self.calibration.direction
        ticks = min(max(round(self.calibration.angle_to_ticks(angle_rad)), 0), ax.POSITION_MAX_TICKS)
        with self._lock:
            self._set("present_position", ticks)
            self._set("present_speed", ax.direction_bit_from_signed(round(d * speed_rad_s / ax.SPEED_RAD_S_PER_UNIT)))
            self._set("present_load", ax.direction_bit_from_signed(round(d * load * ax.LOAD_MAX_UNITS)))
            if voltage_v is not None:
                self._set("present_voltage", min(max(round(voltage_v / ax.VOLTAGE_V_PER_UNIT), 0), 255))
            if temperature_c is not None:
                self._set("present_temperature", min(max(round(temperature_c), 0), 255))
            margin = max(self.register("cw_compliance_margin"), 1)
            self._set("moving", int(abs(self.goal_ticks - ticks) > margin))

    def snap_to_goal(self) -> None:
        """An ideal servo: present position = goal (for tests without physics)."""
        self.set_present(self.goal_angle_rad)

    def _advance_motion(self) -> None:
        """moves_itself: the present position walks towards the goal for the time since the last call."""
        now = time.monotonic()
        dt, self._motion_t = now - self._motion_t, now
        if not self.moves_itself:
            return  # the simulator feeds the present state (set_present)
        if not self.torque_active:
            self._set("present_speed", 0)
            return
        units = self.register("moving_speed")
        speed_rad_s = NO_LOAD_SPEED_RAD_S if units == 0 else min(units * ax.SPEED_RAD_S_PER_UNIT, NO_LOAD_SPEED_RAD_S)
        present, goal = self.register("present_position"), self.goal_ticks
        step = speed_rad_s * ax.TICKS_PER_RAD * dt
        ticks = goal if abs(goal - present) <= step else present + math.copysign(step, goal - present)
        ticks = round(ticks) if abs(goal - ticks) >= 1 else goal
        moving = ticks != goal
        self._set("present_position", ticks)
        self._set("present_speed", ax.direction_bit_from_signed(
            round(math.copysign(speed_rad_s, goal - present) / ax.SPEED_RAD_S_PER_UNIT) if moving else 0))
        self._set("moving", int(moving))

    # ------------------------------------------------------------------------------------------ wire side
    def on_replug(self) -> None:
        self.framer.reset()

    def on_bytes(self, data: bytes) -> None:
        if self.check_baud:
            baud = self.wire_baud()
            if baud is not None and abs(baud - ax.baud_from_register(self.register("baud_rate"))) > 0.03 * baud:
                return  # at the wrong baud the servo sees framing garbage
        for packet in self.framer.feed(data):
            self._on_packet(packet)

    def _on_packet(self, packet: bytes) -> None:
        servo_id, instruction, params = packet[2], packet[4], packet[5:-1]
        me = self.servo_id
        if servo_id not in (me, BROADCAST_ID):
            return  # another servo's packet on the shared bus
        self.instructions_received += 1
        self._advance_motion()
        self._reply_id = me  # the id this instruction was sent to, even if it changes the ID register
        level = self.register("status_return_level")  # as it was when the instruction came (RESET changes it)
        if checksum(packet[2:-1]) != packet[-1]:
            reply: tuple[int, bytes, int] | None = (ax.ERR_CHECKSUM, b"", ax.STATUS_RETURN_READ)
        else:
            reply = self._execute(instruction, params, me, broadcast=servo_id == BROADCAST_ID)
        if reply is not None and servo_id == me and level >= reply[2]:
            self._status(reply[0], reply[1])

    def _execute(self, instruction: int, params: bytes, me: int, broadcast: bool) -> tuple[int, bytes, int] | None:
        """Carry out one instruction: (error byte, data, the lowest status return level that answers it), or None
        for one that is never answered (a broadcast SYNC_WRITE). PING and a bad instruction are answered at any
        level, READ from level 1, the rest at level 2 (e-Manual, Status Return Level)."""
        if instruction == INST_PING:
            return 0, b"", ax.STATUS_RETURN_PING_ONLY
        if instruction == INST_READ:
            error, data = (ax.ERR_INSTRUCTION, b"") if len(params) != 2 else self._read(params[0], params[1])
            return error, data, ax.STATUS_RETURN_READ
        if instruction in (INST_WRITE, INST_REG_WRITE):
            return self._write_instruction(instruction, params), b"", ax.STATUS_RETURN_ALL
        if instruction == INST_ACTION:
            return self._action_instruction(), b"", ax.STATUS_RETURN_ALL
        if instruction == INST_RESET:
            self._reset_memory()  # factory reset: ID back to 1, as on the real servo
            return 0, b"", ax.STATUS_RETURN_ALL
        if instruction == INST_SYNC_WRITE and broadcast and len(params) >= 2:
            self._sync_write_instruction(me, params)
            return None
        return ax.ERR_INSTRUCTION, b"", ax.STATUS_RETURN_PING_ONLY

    def _write_instruction(self, instruction: int, params: bytes) -> int:
        """WRITE applies at once; REG_WRITE holds the write until ACTION. The status packet's error byte."""
        error = ax.ERR_INSTRUCTION if len(params) < 2 else self._check_write(params[0], params[1:])
        if not error:
            if instruction == INST_WRITE:
                error = self._apply_write(params[0], params[1:])
            else:
                self._registered = (params[0], bytes(params[1:]))
                self._set("registered", 1)
        return error

    def _action_instruction(self) -> int:
        """The REG_WRITE held, applied now. The status packet's error byte."""
        error = ax.ERR_INSTRUCTION  # ACTION with nothing registered (e-Manual, Protocol 1.0 error bit 6)
        if self._registered is not None:
            error = self._apply_write(*self._registered)
            self._registered = None
            self._set("registered", 0)
        return error

    def _sync_write_instruction(self, me: int, params: bytes) -> None:
        """This servo's block of a broadcast SYNC_WRITE, if it has one (`me`: its ID when the packet came)."""
        address, size = params[0], params[1]
        for at in range(2, len(params) - size, size + 1):
            if params[at] == me and not self._check_write(address, params[at + 1:at + 1 + size]):
                self._apply_write(address, params[at + 1:at + 1 + size])

    # --------------------------------------------------------------------------------------- control table
    def _reset_memory(self) -> None:
        self.memory[:] = bytes(ax.TABLE_SIZE_BYTES)
        for name in T:
            self._set(name, T[name].default)

    def _set(self, name: str, value: int) -> None:
        field = T[name]
        self.memory[field.address:field.address + field.size_bytes] = int(value).to_bytes(field.size_bytes, "little")

    def _read(self, address: int, length: int) -> tuple[int, bytes]:
        if length == 0 or address + length > ax.TABLE_SIZE_BYTES:
            return ax.ERR_RANGE, b""
        return 0, bytes(self.memory[address:address + length])

    def _check_write(self, address: int, data: bytes) -> int:
        """Range error (nothing written) for read-only fields, values above a field's maximum, or EEPROM
        writes while Lock is set."""
        end = address + len(data)
        if not data or end > ax.TABLE_SIZE_BYTES:
            return ax.ERR_RANGE
        trial = bytearray(self.memory)
        trial[address:end] = data
        for field in T.values():
            if field.address < end and address < field.address + field.size_bytes:
                value = int.from_bytes(trial[field.address:field.address + field.size_bytes], "little")
                if not field.writable or not field.min_value <= value <= self._max_value(field, trial):
                    return ax.ERR_RANGE
                if field.address < T["torque_enable"].address and self.register("lock"):
                    return ax.ERR_RANGE
        return 0

    @staticmethod
    def _max_value(field: ax.Field, memory: bytes) -> int:
        """A field's largest value; Moving Speed takes 0..2047 in wheel mode (both angle limits 0)."""
        if field is T["moving_speed"]:
            cw, ccw = (int.from_bytes(memory[T[f].address:T[f].address + 2], "little")
                       for f in ("cw_angle_limit", "ccw_angle_limit"))
            if cw == ccw == 0:
                return ax.WHEEL_SPEED_MAX_UNITS
        return field.max_value

    def _apply_write(self, address: int, data: bytes) -> int:
        self.memory[address:address + len(data)] = data
        goal_field = T["goal_position"]
        if address < goal_field.address + 2 and goal_field.address < address + len(data):
            cw, ccw = self.register("cw_angle_limit"), self.register("ccw_angle_limit")
            if not (cw == ccw == 0) and not cw <= self.register("goal_position") <= ccw:
                return ax.ERR_ANGLE_LIMIT  # the servo stops at the limit (goal_ticks clamps)
        return 0

    def _condition_bits(self) -> int:
        bits = 0
        volts = self.register("present_voltage")
        if not self.register("min_voltage_limit") <= volts <= self.register("max_voltage_limit"):
            bits |= ax.ERR_INPUT_VOLTAGE
        if self.register("present_temperature") > self.register("temperature_limit"):
            bits |= ax.ERR_OVERHEATING
        return bits

    def _status(self, error: int, data: bytes = b"") -> None:
        error |= self._condition_bits() | self.fault_error_bits
        if error & self.register("shutdown"):
            self._set("torque_limit", 0)  # alarm shutdown (e-Manual: Torque Limit becomes 0; Torque Enable stays)
        if self.drop_replies:
            return
        body = bytes((self._reply_id, len(data) + 2, error & 0x7F)) + data
        crc = checksum(body)
        if self.corrupt_replies:
            crc ^= 0xFF
        delay_s = self.register("return_delay_time") * 2e-6
        if delay_s > 0:
            time.sleep(delay_s)
        self.send(b"\xff\xff" + body + bytes((crc,)))

