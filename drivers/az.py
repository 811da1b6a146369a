"""The Modbus register map of an AZ-style axis drive, in one table (docs/design.md,
"Modbus drives").

Modelled on the Oriental Motor AZ "direct data operation": holding registers,
32-bit values as two registers, upper word first. The driver (``headd.drivers.modbus``)
and the simulated drives both read their addresses, bits
and units from here, so the map can be checked against the drive's manual in
one place before production.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Register:
    """One 32-bit value: two holding registers from ``address``, upper word first."""

    address: int
    unit: str
    writable: bool
    signed: bool
    doc: str


# The map. Each entry is two registers wide.
REGISTERS: dict[str, Register] = {
    "operation_type": Register(0x005A, "", True, False, "direct data: 1 = absolute positioning"),
    "target_position": Register(0x005C, "step", True, True, "direct data: target"),
    "speed": Register(0x005E, "Hz", True, False, "direct data: operating speed [step/s]"),
    # The AZ's unit is 0.001 kHz/s, i.e. 1 Hz/s.
    "acceleration": Register(0x0060, "Hz/s", True, False, "direct data: acceleration rate"),
    "deceleration": Register(0x0062, "Hz/s", True, False, "direct data: deceleration rate"),
    "current": Register(0x0064, "0.1 %", True, False, "direct data: operating current"),
    "trigger": Register(0x0066, "", True, False,
                        "1 = take the direct data and start; reads 0 once taken"),
    "driver_input": Register(0x007C, "bits", True, False, "remote inputs, see INPUT_*"),
    "driver_output": Register(0x007E, "bits", False, False, "remote outputs, see OUTPUT_*"),
    "alarm": Register(0x0080, "code", False, False, "present alarm code, 0 = none"),
    "feedback_position": Register(0x00CC, "step", False, True, "encoder position"),
    "feedback_speed": Register(0x00D0, "Hz", False, True, "encoder speed [step/s]"),
}

OPERATION_ABSOLUTE = 1
TRIGGER_START = 1
CURRENT_FULL = 1000                  # 100.0 %

# Driver input bits (0x007C).
INPUT_START = 1 << 3
INPUT_ZHOME = 1 << 4
INPUT_STOP = 1 << 5
INPUT_FREE = 1 << 6
INPUT_ALM_RST = 1 << 7

# Driver output bits (0x007E). HOME-END is not in the design's list: it is bit 4 of
# the AZ's default output assignment, and the only way the map says "homed".
OUTPUT_HOME_END = 1 << 4
OUTPUT_READY = 1 << 5
OUTPUT_ALM = 1 << 7
OUTPUT_BUSY = 1 << 8
OUTPUT_MOVE = 1 << 13
OUTPUT_IN_POS = 1 << 14

# Contiguous blocks the driver reads or writes in one request.
DIRECT_DATA = (REGISTERS["operation_type"].address, 14)     # 0x005A..0x0067, up to trigger
CONFIRM = (REGISTERS["operation_type"].address, 40)         # 0x005A..0x0081, with status
STATUS = (REGISTERS["driver_input"].address, 6)             # 0x007C..0x0081
FEEDBACK = (REGISTERS["feedback_position"].address, 6)      # 0x00CC..0x00D1
REGISTER_SPACE = 0x0100             # what the simulated drive serves: 0x0000..0x00FF

# Present alarm codes (AZ manual, to verify): what a fault report says.
ALARM_TEXT: dict[int, str] = {
    0x10: "excessive position deviation",
    0x20: "overcurrent",
    0x21: "main circuit overheat",
    0x22: "overvoltage",
    0x25: "undervoltage",
    0x26: "motor overheat",
    0x30: "overload",
    0x31: "overspeed",
    0x41: "EEPROM error",
    0x42: "initial sensor error",
    0x4A: "return-to-home incomplete",
    0x60: "both limit sensors on",
    0x62: "return-to-home error",
    0x66: "hardware overtravel",
    0x67: "software overtravel",
    0x70: "abnormal operation data",
    0x84: "RS-485 communication error",
    0x85: "RS-485 communication timeout",
    0xF0: "CPU error",
}

# Modbus exception codes, for messages.
EXCEPTION_TEXT: dict[int, str] = {
    1: "illegal function", 2: "illegal data address", 3: "illegal data value",
    4: "device failure", 5: "acknowledge", 6: "device busy", 8: "memory parity error",
    10: "gateway path unavailable", 11: "gateway target did not respond",
}


def alarm_text(code: int) -> str:
    return f"alarm 0x{code:02X} {ALARM_TEXT.get(code, 'unknown alarm')}"


def words(value: int) -> list[int]:
    """A 32-bit value (two's complement if negative) as two registers, upper first."""
    if not -(1 << 31) <= value < (1 << 32):
        raise ValueError(f"{value} does not fit in 32 bits")
    value &= 0xFFFFFFFF
    return [value >> 16, value & 0xFFFF]


def value_at(registers: Sequence[int], start: int, name: str) -> int:
    """The value of ``name`` from a block of registers read from address ``start``."""
    reg = REGISTERS[name]
    i = reg.address - start
    if i < 0 or i + 2 > len(registers):
        raise ValueError(f"{name} (0x{reg.address:04X}) is not in the block read from "
                         f"0x{start:04X} ({len(registers)} registers)")
    raw = (registers[i] << 16) | registers[i + 1]
    if reg.signed and raw & 0x80000000:
        raw -= 1 << 32
    return raw


def block(start: int, count: int, values: dict[str, int]) -> list[int]:
    """Registers ``start`` .. ``start + count`` holding ``values`` (the rest zero)."""
    regs = [0] * count
    for name, value in values.items():
        i = REGISTERS[name].address - start
        if i < 0 or i + 2 > count:
            raise ValueError(f"{name} is outside the block 0x{start:04X}+{count}")
        regs[i:i + 2] = words(value)
    return regs
