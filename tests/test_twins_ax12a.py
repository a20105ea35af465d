"""The AX-12A twin against the stock dynamixel-sdk (PortHandler + PacketHandler(1.0)), not our driver.

Addresses and values are the AX-12A e-manual's, written out here rather than taken from the shared table,
so a wrong entry in the table would show up.
"""
import dynamixel_sdk as dxl
import pytest
import serial

from sim_harness.twins.ax12a_twin import Ax12aTwin
from sim_harness.twins.ax12a_wire import INST_ACTION, INST_READ, INST_REG_WRITE, instruction_packet

ADDR_MODEL, ADDR_ID, ADDR_RETURN_DELAY, ADDR_CW_LIMIT, ADDR_CCW_LIMIT = 0, 3, 5, 6, 8
ADDR_STATUS_RETURN_LEVEL, ADDR_TORQUE_ENABLE, ADDR_GOAL, ADDR_SPEED = 16, 24, 30, 32
ADDR_PRESENT_POSITION, ADDR_PRESENT_LOAD, ADDR_PRESENT_VOLTAGE, ADDR_PRESENT_TEMPERATURE = 36, 40, 42, 43
ADDR_TORQUE_LIMIT, ADDR_PUNCH = 34, 48


@pytest.fixture
def twin():
    with Ax12aTwin(servo_id=1) as t:
        yield t


class PatientPortHandler(dxl.PortHandler):
    """The stock port handler with a longer reply timeout. The stock one waits 34 ms of wall-clock time, which a
    twin thread on a busy 2-core test machine sometimes misses; that would measure the machine, not the
    protocol. Framing, checksums and parsing stay the stock SDK's."""

    SLACK_MS = 250.0

    def setPacketTimeout(self, packet_length):
        super().setPacketTimeout(packet_length)
        self.packet_timeout += self.SLACK_MS


@pytest.fixture
def sdk(twin):
    port = PatientPortHandler(twin.port_path)
    assert port.openPort()
    assert port.setBaudRate(1_000_000)
    yield port, dxl.PacketHandler(1.0)
    port.closePort()


def test_ping_returns_model_number_12(sdk):
    port, packet = sdk
    model, result, error = packet.ping(port, 1)
    assert (model, result, error) == (12, dxl.COMM_SUCCESS, 0)


def test_other_id_does_not_answer(sdk):
    port, packet = sdk
    _, result, _ = packet.ping(port, 7)
    assert result == dxl.COMM_RX_TIMEOUT


def test_read_model_number_and_defaults(sdk):
    port, packet = sdk
    assert packet.read2ByteTxRx(port, 1, ADDR_MODEL) == (12, dxl.COMM_SUCCESS, 0)
    assert packet.read1ByteTxRx(port, 1, ADDR_RETURN_DELAY) == (250, dxl.COMM_SUCCESS, 0)
    assert packet.read2ByteTxRx(port, 1, ADDR_CCW_LIMIT) == (1023, dxl.COMM_SUCCESS, 0)
    assert packet.read1ByteTxRx(port, 1, ADDR_STATUS_RETURN_LEVEL) == (2, dxl.COMM_SUCCESS, 0)


def test_write_goal_position_and_read_it_back(sdk, twin):
    port, packet = sdk
    assert packet.write2ByteTxRx(port, 1, ADDR_GOAL, 700) == (dxl.COMM_SUCCESS, 0)
    assert packet.read2ByteTxRx(port, 1, ADDR_GOAL) == (700, dxl.COMM_SUCCESS, 0)
    assert twin.goal_ticks == 700
    assert packet.write2ByteTxRx(port, 1, ADDR_SPEED, 300) == (dxl.COMM_SUCCESS, 0)
    assert twin.moving_speed_rad_s == pytest.approx(300 * 0.111 * 2 * 3.141592653589793 / 60)
    assert packet.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1) == (dxl.COMM_SUCCESS, 0)
    assert twin.torque_enabled


def test_present_state_from_simulator(sdk, twin):
    port, packet = sdk
    twin.set_present(0.0, load=-0.5, voltage_v=11.1, temperature_c=41)
    assert packet.read2ByteTxRx(port, 1, ADDR_PRESENT_POSITION) == (512, dxl.COMM_SUCCESS, 0)
    load, _, _ = packet.read2ByteTxRx(port, 1, ADDR_PRESENT_LOAD)
    assert load == 1024 + 512  # bit 10 = clockwise
    assert packet.read1ByteTxRx(port, 1, ADDR_PRESENT_VOLTAGE)[0] == 111
    assert packet.read1ByteTxRx(port, 1, ADDR_PRESENT_TEMPERATURE)[0] == 41


@pytest.mark.parametrize("bits", [1, 2, 4, 8, 16, 32, 64, 0x24])
def test_fault_error_bits_reach_the_sdk_error_byte(sdk, twin, bits):
    port, packet = sdk
    twin.fault_error_bits = bits
    _, result, error = packet.read2ByteTxRx(port, 1, ADDR_PRESENT_POSITION)
    assert (result, error) == (dxl.COMM_SUCCESS, bits)


def test_condition_bits_from_present_state(sdk, twin):
    port, packet = sdk
    twin.set_present(0.0, voltage_v=5.0, temperature_c=80)  # below min voltage 6.0 V, above limit 70 °C
    _, _, error = packet.read1ByteTxRx(port, 1, ADDR_PRESENT_VOLTAGE)
    assert error == 0x01 | 0x04


def test_overload_alarm_shutdown_zeroes_torque_limit(sdk, twin):
    port, packet = sdk
    packet.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1)
    twin.fault_error_bits = 0x20  # overload is in the default shutdown mask (36)
    assert packet.read1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE) == (1, dxl.COMM_SUCCESS, 0x20)  # enable stays 1
    assert packet.read2ByteTxRx(port, 1, ADDR_TORQUE_LIMIT)[0] == 0  # e-Manual: Torque Limit becomes 0
    assert not twin.torque_active
    twin.fault_error_bits = 0
    assert packet.write2ByteTxRx(port, 1, ADDR_TORQUE_LIMIT, 1023) == (dxl.COMM_SUCCESS, 0)
    assert twin.torque_active  # writing the limit again is what brings the servo back


def test_action_with_nothing_registered_is_an_instruction_error(twin):
    raw = serial.Serial(twin.port_path, baudrate=1_000_000, timeout=0.5)
    raw.write(instruction_packet(1, INST_ACTION))
    assert raw.read(6)[4] == 0x40
    raw.close()


def test_moving_speed_range_depends_on_the_mode(sdk, twin):
    port, packet = sdk
    assert packet.write2ByteTxRx(port, 1, ADDR_SPEED, 1023) == (dxl.COMM_SUCCESS, 0)
    assert packet.write2ByteTxRx(port, 1, ADDR_SPEED, 2047) == (dxl.COMM_SUCCESS, 8)  # joint mode: ≤ 1023
    packet.write4ByteTxRx(port, 1, ADDR_CW_LIMIT, 0)  # CW = CCW = 0: wheel mode
    assert packet.write2ByteTxRx(port, 1, ADDR_SPEED, 2047) == (dxl.COMM_SUCCESS, 0)  # 1023 clockwise
    assert packet.write2ByteTxRx(port, 1, ADDR_SPEED, 2048) == (dxl.COMM_SUCCESS, 8)


@pytest.mark.parametrize("punch, error", [(0x1F, 8), (0x20, 0), (0x3FF, 0), (0x400, 8)])
def test_punch_range(sdk, punch, error):
    port, packet = sdk
    assert packet.write2ByteTxRx(port, 1, ADDR_PUNCH, punch) == (dxl.COMM_SUCCESS, error)


def test_late_replies_do_not_hold_up_the_servo(sdk, twin):
    port, packet = sdk
    twin.reply_delay_s = 0.03
    assert packet.write2ByteTxOnly(port, 1, ADDR_GOAL, 700) == dxl.COMM_SUCCESS
    twin.sync()
    assert twin.register("goal_position") == 700  # applied at once; only the status packet is late
    raw = serial.Serial(twin.port_path, baudrate=1_000_000, timeout=0.5)
    raw.reset_input_buffer()
    raw.write(instruction_packet(1, 1))
    assert raw.read(6) == bytes((0xFF, 0xFF, 1, 2, 0, 0xFC))
    raw.close()


def test_write_errors(sdk, twin):
    port, packet = sdk
    assert packet.write2ByteTxRx(port, 1, ADDR_PRESENT_POSITION, 5) == (dxl.COMM_SUCCESS, 8)  # read-only
    assert packet.write2ByteTxRx(port, 1, ADDR_GOAL, 2000) == (dxl.COMM_SUCCESS, 8)  # > 1023
    assert twin.register("goal_position") == 512  # refused writes change nothing
    packet.write2ByteTxRx(port, 1, ADDR_CW_LIMIT, 300)
    assert packet.write2ByteTxRx(port, 1, ADDR_GOAL, 100) == (dxl.COMM_SUCCESS, 2)  # angle limit
    assert twin.goal_ticks == 300  # the servo stops at the limit


def test_bad_checksum_gets_checksum_error(twin):
    port = serial.Serial(twin.port_path, baudrate=1_000_000, timeout=0.5)
    packet = bytearray(instruction_packet(1, INST_READ, bytes((ADDR_MODEL, 2))))
    packet[-1] ^= 0x01
    port.write(packet)
    reply = port.read(6)
    assert reply[:2] == b"\xff\xff" and reply[2] == 1 and reply[4] == 0x10
    port.close()


def test_unknown_instruction_gets_instruction_error(twin):
    port = serial.Serial(twin.port_path, baudrate=1_000_000, timeout=0.5)
    port.write(instruction_packet(1, 0x33))
    assert port.read(6)[4] == 0x40
    port.close()


def test_status_return_level_zero_needs_sync_for_writes(sdk, twin):
    port, packet = sdk
    assert packet.write1ByteTxRx(port, 1, ADDR_STATUS_RETURN_LEVEL, 0) == (dxl.COMM_SUCCESS, 0)
    # No status packet any more, so TxOnly writes; sync() is what tells the harness they were applied.
    for goal in range(100, 900, 7):
        assert packet.write2ByteTxOnly(port, 1, ADDR_GOAL, goal) == dxl.COMM_SUCCESS
        twin.sync()
        assert twin.register("goal_position") == goal
    assert packet.read2ByteTxRx(port, 1, ADDR_GOAL)[1] == dxl.COMM_RX_TIMEOUT  # reads unanswered at level 0
    raw = serial.Serial(twin.port_path, baudrate=1_000_000, timeout=0.5)
    raw.write(instruction_packet(1, 1))  # PING is answered whatever the level
    assert raw.read(6) == bytes((0xFF, 0xFF, 1, 2, 0, 0xFC))
    raw.close()


def test_sync_write_and_reg_write_action(sdk, twin):
    port, packet = sdk
    group = dxl.GroupSyncWrite(port, packet, ADDR_GOAL, 2)
    group.addParam(1, [0x58, 0x02])  # 600
    group.addParam(9, [0x00, 0x01])  # another servo on the bus
    assert group.txPacket() == dxl.COMM_SUCCESS
    twin.sync()
    assert twin.register("goal_position") == 600
    raw = serial.Serial(twin.port_path, baudrate=1_000_000, timeout=0.5)
    raw.write(instruction_packet(1, INST_REG_WRITE, bytes((ADDR_GOAL, 0x20, 0x03))))  # 800
    raw.read(6)
    assert twin.register("goal_position") == 600 and twin.register("registered") == 1
    raw.write(instruction_packet(0xFE, INST_ACTION))
    twin.sync()
    assert twin.register("goal_position") == 800 and twin.register("registered") == 0
    raw.close()


def test_drop_and_corrupt_replies(sdk, twin):
    port, packet = sdk
    twin.drop_replies = True
    assert packet.ping(port, 1)[1] == dxl.COMM_RX_TIMEOUT
    twin.drop_replies = False
    twin.corrupt_replies = True
    assert packet.ping(port, 1)[1] == dxl.COMM_RX_CORRUPT
    twin.corrupt_replies = False
    assert packet.ping(port, 1)[1] == dxl.COMM_SUCCESS


def test_wrong_baud_is_not_understood(twin):
    port = dxl.PortHandler(twin.port_path)
    port.openPort()
    port.setBaudRate(57600)
    assert dxl.PacketHandler(1.0).ping(port, 1)[1] == dxl.COMM_RX_TIMEOUT
    port.closePort()


def test_change_id(sdk, twin):
    port, packet = sdk
    assert packet.write1ByteTxRx(port, 1, ADDR_ID, 5)[0] == dxl.COMM_SUCCESS  # answered as id 1
    assert twin.servo_id == 5
    assert packet.ping(port, 5)[:2] == (12, dxl.COMM_SUCCESS)
