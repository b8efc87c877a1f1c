"""Feetech driver on the unmodified PyPI ``feetech-servo-sdk`` (module ``scservo_sdk``).

STS/SMS (protocol_end 0): little-endian, positions sign-magnitude with the sign in
bit 15. SCS (protocol_end 1): big-endian, unsigned. The SDK keeps the byte order in
a module global (servo-buses.md §5.6), so this driver never uses the SDK's word
helpers: it reads and writes raw bytes and encodes them per bus (tables.ServoModel).
The packet timeout fix lives in sdk_fixes.py; ``clearPort()`` of this SDK does not
clear RX (§5.11), so ``recover()`` calls ``reset_input_buffer()`` itself.
"""

from __future__ import annotations

import numpy as np

from robodance.hardware import tables
from robodance.hardware.bus import (HardwareStatus, SdkBus, ServoInfo, checksum_read_packet, checksum_replies_ok,
                                    checksum_reply_ok, with_checksum)


class FeetechBus(SdkBus):
    _ID_IDX, _ERR_IDX, _PARAM_IDX = 2, 4, 5

    def __init__(self, port_name: str, *, protocol_end: int, **kw) -> None:
        if protocol_end not in (0, 1):
            raise ValueError(f"Feetech protocol_end must be 0 (STS/SMS) or 1 (SCS), got {protocol_end}")
        self.protocol = tables.STS if protocol_end == 0 else tables.SCS
        self.protocol_end = protocol_end
        self._GOAL_DTYPE = "<u2" if protocol_end == 0 else ">u2"
        super().__init__(port_name, **kw)
        self._sw_head = None

    sdk_name = "feetech-servo-sdk"

    def _sdk(self):
        import scservo_sdk

        return scservo_sdk

    def _new_packet_handler(self):
        import scservo_sdk

        return scservo_sdk.PacketHandler(self.protocol_end)

    def _rx_packet(self):
        return self.ph.rxPacket(self.port)

    def _request(self, ids, reg) -> int:
        if self.protocol == tables.STS and len(ids) > 1:
            return self.ph.syncReadTx(self.port, reg.addr, reg.size, list(ids), len(ids))
        return self.ph.readTx(self.port, ids[0], reg.addr, reg.size)

    def max_read_group(self) -> int:
        return len(self.ids) if self.protocol == tables.STS else 1   # SCS: no sync read

    def _encode_goal(self, t: int) -> list[int]:
        if self.protocol == tables.STS:
            v = (-t) | 0x8000 if t < 0 else t
            return [v & 0xFF, (v >> 8) & 0xFF]
        return [(t >> 8) & 0xFF, t & 0xFF]

    def _goal_words(self, ticks: np.ndarray) -> np.ndarray:
        if self.protocol == tables.STS:          # sign-magnitude, sign in bit 15 (as _encode_goal)
            return np.where(ticks < 0, (-ticks) | 0x8000, ticks) & 0xFFFF
        return ticks & 0xFFFF

    def _sync_write_packet(self, params: bytes) -> bytes | None:
        """FF FF FE LEN 83 addr size params checksum (the SDK's syncWriteTxOnly bytes)."""
        if self._sw_head is None:
            self._sw_head = bytes([0xFF, 0xFF, 0xFE, len(params) + 4, 0x83, self._goal_reg.addr,
                                   self._goal_reg.size])
        return with_checksum(self._sw_head + params)

    def _request_packet(self, ids):
        """STS: the SDK's syncReadTx bytes (FF FF FE LEN 82 addr size ids checksum); SCS and a
        single servo (the SDK's readTx): None."""
        if self.protocol != tables.STS or len(ids) < 2:
            return None
        a, size, n = self._pos_reg.addr, self._pos_reg.size, len(ids)
        return with_checksum(bytes([0xFF, 0xFF, 0xFE, n + 4, 0x82, a, size, *ids])), (6 + size) * n

    def _replies_ok(self, rows: np.ndarray, size: int) -> np.ndarray:
        return checksum_replies_ok(rows, size)

    def _reply_ok(self, pkt: bytes, size: int) -> bool:
        return checksum_reply_ok(pkt, size)

    def hardware_flags(self, servo_id: int, err: int) -> int:
        return err & tables.FEETECH_HARDWARE_MASK

    def ping(self, servo_id: int) -> ServoInfo | None:
        # the SDK's ping decodes the model with the global byte order: read it ourselves
        _, comm, _ = self._call(self.ph.ping, self.port, servo_id)
        if not self._ok(comm):
            return None
        data, _ = self.read_bytes(servo_id, 3, 2)
        if data is None:
            return None
        number = int.from_bytes(data, "little" if self.protocol == tables.STS else "big")
        m = tables.model_by_number(self.protocol, number)
        return ServoInfo(servo_id, number, m.name if m else None)

    def unlock_eeprom(self, servo_id: int, unlock: bool) -> None:
        """STS: Lock (55) 0 while configuring EEPROM, 1 in operation (as LeRobot does)."""
        m = self.model_of(servo_id)
        if m.has("lock"):
            self.write(servo_id, "lock", 0 if unlock else 1)

    def _status_block(self, servo_id: int) -> tuple[int, int]:
        # one block: voltage (62), temperature (63) and, on STS, Status (65)
        m = self.model_of(servo_id)
        return m.reg("present_voltage").addr, (4 if m.has("status") else 2)

    def _status_from_block(self, servo_id: int, data: bytes, err: int, *, retries: int | None = None) -> HardwareStatus:
        m = self.model_of(servo_id)
        bits = err & tables.FEETECH_HARDWARE_MASK
        if m.has("status") and len(data) >= 4:
            bits |= data[3] & tables.FEETECH_HARDWARE_MASK
        return HardwareStatus(servo_id, bits, tables.error_names(bits, tables.FEETECH_ERROR_BITS),
                              data[0] * m.voltage_unit_v, float(data[1]))

    def _read_packet(self, servo_id: int, addr: int, size: int) -> bytes:
        """The SDK's readTx bytes: FF FF ID 04 02 addr size checksum."""
        return checksum_read_packet(servo_id, addr, size)

    def write_bytes_per_tick(self) -> int:
        return 8 + len(self.ids) * (1 + self._goal_reg.size)

    def read_bytes_per_servo(self) -> int:
        return 6 + self._pos_reg.size

    def request_overhead_bytes(self) -> int:
        return 8

    def request_bytes_per_servo(self) -> int:
        return 1
