"""Dynamixel driver on the unmodified ``dynamixel_sdk`` (Protocol 2.0 X series; Protocol 1.0 AX/MX).

SDK defects are worked around in sdk_fixes.py only: the P2 packet handler comes from
``sdk_fixes.protocol2_packet_handler()`` (TX byte stuffing), the P1 bulk read goes
through ``sdk_fixes.bulk_read_tx`` (TypeError in GroupBulkRead). Reads are unsigned
in the SDK; positions are decoded here (two's complement int32 on X, uint16 on P1).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from robodance.hardware import sdk_fixes, tables
from robodance.hardware.bus import (HardwareStatus, SdkBus, ServoInfo, ServoSilentError, checksum_read_packet,
                                    checksum_replies_ok, checksum_reply_ok, crc16, crc16_position_table, crc16_rows,
                                    with_checksum)


class DynamixelBus(SdkBus):
    def __init__(self, port_name: str, *, protocol: float, **kw) -> None:
        if protocol not in (1.0, 2.0):
            raise ValueError(f"Dynamixel protocol must be 1.0 or 2.0, got {protocol}")
        self.protocol = tables.DXL2 if protocol == 2.0 else tables.DXL1
        if self.protocol == tables.DXL2:
            self._ID_IDX, self._ERR_IDX, self._PARAM_IDX = 4, 8, 9
            self._TRAILER = 2
        else:
            self._ID_IDX, self._ERR_IDX, self._PARAM_IDX = 2, 4, 5
            self._GOAL_DTYPE = "<u2"
        super().__init__(port_name, **kw)
        self._bulk = None
        self._rr = 0
        self._sw_head = None
        self._crc_tabs: dict[int, np.ndarray] = {}
        self._reply_head: dict[int, tuple] = {}

    sdk_name = "dynamixel-sdk"

    def _sdk(self):
        import dynamixel_sdk

        return dynamixel_sdk

    def _new_packet_handler(self):
        if self.protocol == tables.DXL2:
            return sdk_fixes.protocol2_packet_handler()
        from dynamixel_sdk.protocol1_packet_handler import Protocol1PacketHandler

        return Protocol1PacketHandler()

    def _rx_packet(self):
        if self.protocol == tables.DXL2:
            return self.ph.rxPacket(self.port, False)
        return self.ph.rxPacket(self.port)

    @property
    def _all_mx(self) -> bool:
        return all(m.name != "AX-12A" for _, m in self.servos)

    def _request(self, ids, reg) -> int:
        if self.protocol == tables.DXL2:
            return self.ph.syncReadTx(self.port, reg.addr, reg.size, list(ids), len(ids), False)
        if len(ids) > 1:
            # P1 has no sync read; MX has bulk read (through the SDK-bug workaround)
            from dynamixel_sdk import GroupBulkRead

            if self._bulk is None or tuple(self._bulk.data_dict) != tuple(ids):
                self._bulk = GroupBulkRead(self.port, self.ph)
                for i in ids:
                    self._bulk.addParam(i, reg.addr, reg.size)
            return sdk_fixes.bulk_read_tx(self._bulk)
        return self.ph.readTx(self.port, ids[0], reg.addr, reg.size)

    def max_read_group(self) -> int:
        if self.protocol == tables.DXL1 and not self._all_mx:
            return 1            # AX: no sync/bulk read, one pipelined read per tick
        return len(self.ids)

    def _encode_goal(self, t: int) -> list[int]:
        if self.protocol == tables.DXL2:
            return [t & 0xFF, (t >> 8) & 0xFF, (t >> 16) & 0xFF, (t >> 24) & 0xFF]
        return [t & 0xFF, (t >> 8) & 0xFF]

    def _goal_words(self, ticks: np.ndarray) -> np.ndarray:
        return ticks if self.protocol == tables.DXL2 else ticks & 0xFFFF

    def _sync_write_packet(self, params: bytes) -> bytes | None:
        """Protocol 2.0: FF FF FD 00 FE LEN 83 addr size params CRC (syncWriteTxOnly's bytes);
        None when the packet would need byte stuffing (the SDK path, with the fix, sends it).
        Protocol 1.0: FF FF FE LEN 83 addr size params checksum."""
        a, size = self._goal_reg.addr, self._goal_reg.size
        if self.protocol == tables.DXL2:
            if self._sw_head is None:
                ln = len(params) + 7
                self._sw_head = bytes([0xFF, 0xFF, 0xFD, 0x00, 0xFE, ln & 0xFF, ln >> 8, 0x83,
                                       a & 0xFF, a >> 8, size & 0xFF, size >> 8])
            body = self._sw_head + params
            if body.find(b"\xff\xff\xfd", 4) >= 0:
                return None
            c = self._crc(body)
            return body + bytes((c & 0xFF, c >> 8))
        if self._sw_head is None:
            self._sw_head = bytes([0xFF, 0xFF, 0xFE, len(params) + 4, 0x83, a, size])
        body = self._sw_head + params
        return with_checksum(body)

    def _crc(self, body: bytes) -> int:
        """crc16(body) by the position table of its length (the goal write: one per tick)."""
        tab = self._crc_tabs.get(len(body))
        if tab is None:
            tab = self._crc_tabs[len(body)] = crc16_position_table(len(body))
        return int(crc16_rows(np.frombuffer(body, dtype=np.uint8)[None, :], tab)[0])

    def _request_packet(self, ids):
        """P2: the SDK's syncReadTx bytes (FF FF FD 00 FE LEN 82 addr size ids CRC); P1: None."""
        if self.protocol != tables.DXL2 or not ids:
            return None
        a, size, n = self._pos_reg.addr, self._pos_reg.size, len(ids)
        body = bytes([0xFF, 0xFF, 0xFD, 0x00, 0xFE, (n + 7) & 0xFF, (n + 7) >> 8, 0x82,
                      a & 0xFF, a >> 8, size & 0xFF, size >> 8, *ids])
        if body.find(b"\xff\xff\xfd", 4) >= 0:
            return None                          # needs stuffing: the SDK path (with the fix) sends it
        c = crc16(body)
        return body + bytes((c & 0xFF, c >> 8)), (11 + size) * n

    def _replies_ok(self, rows: np.ndarray, size: int) -> np.ndarray:
        L = rows.shape[1]
        if self.protocol == tables.DXL2:
            head = self._reply_head.get(size)
            if head is None:
                head = self._reply_head[size] = (np.array([0, 1, 2, 3, 5, 6, 7]),
                                                  np.array([0xFF, 0xFF, 0xFD, 0, (size + 4) & 0xFF, (size + 4) >> 8, 0x55],
                                                           dtype=np.uint8), crc16_position_table(L - 2))
            cols, want, tab = head
            crc = rows[:, L - 2].astype(np.uint16) | (rows[:, L - 1].astype(np.uint16) << 8)
            return (rows[:, cols] == want).all(axis=1) & (crc16_rows(rows[:, :L - 2], tab) == crc)
        return checksum_replies_ok(rows, size)

    def _reply_ok(self, pkt: bytes, size: int) -> bool:
        if self.protocol == tables.DXL2:
            return (pkt[0] == 0xFF and pkt[1] == 0xFF and pkt[2] == 0xFD and pkt[3] == 0 and pkt[5] == size + 4
                    and pkt[6] == 0 and pkt[7] == 0x55 and crc16(pkt, -2) == (pkt[-2] | pkt[-1] << 8))
        return checksum_reply_ok(pkt, size)

    def hardware_flags(self, servo_id: int, err: int) -> int:
        if self.protocol == tables.DXL2:
            return err & tables.DXL2_ALERT
        return err & tables.DXL1_HARDWARE_MASK

    # ---- discovery
    def ping(self, servo_id: int) -> ServoInfo | None:
        number, comm, _ = self._call(self.ph.ping, self.port, servo_id)
        if not self._ok(comm):
            return None
        m = tables.model_by_number(self.protocol, number)
        return ServoInfo(servo_id, number, m.name if m else None)

    def broadcast_scan(self) -> dict[int, ServoInfo] | None:
        if self.protocol != tables.DXL2:
            return None
        data, comm = self._call(self.ph.broadcastPing, self.port)
        if not self._ok(comm):
            return {}
        out = {}
        for i, (number, _fw) in data.items():
            m = tables.model_by_number(self.protocol, number)
            out[i] = ServoInfo(i, number, m.name if m else None)
        return out

    def broadcast_torque_off(self) -> None:
        """Emergency: one broadcast write of Torque Enable = 0 (no reply; P2 and P1)."""
        addr = self.servos[0][1].reg("torque_enable").addr
        self._call(self.ph.write1ByteTxOnly, self.port, 0xFE, addr, 0)

    # ---- status
    def _status_block(self, servo_id: int) -> tuple[int, int]:
        if self.protocol == tables.DXL2:
            return 144, 3                                    # voltage (2), temperature (1)
        return self.model_of(servo_id).reg("present_voltage").addr, 2

    def _status_from_block(self, servo_id: int, data: bytes, err: int, *, retries: int | None = None) -> HardwareStatus:
        m = self.model_of(servo_id)
        if self.protocol == tables.DXL2:
            bits = 0
            if err & tables.DXL2_ALERT:                      # Hardware Error Status only on alert
                # read until two replies agree: the SDK's readTxRx takes any reply of that ID, so a late
                # reply to an earlier read of this servo (its voltage, 120 = 12.0 V) read as the error
                # byte ("motor encoder, electrical shock, overload" for an overheat; QA, session 13)
                seen: list[int] = []
                while len(seen) < 4 and (len(seen) < 2 or seen[-1] != seen[-2]):
                    hw, _ = self.read_bytes(servo_id, m.reg("hardware_error_status").addr, 1, retries=retries)
                    if hw is None:
                        raise ServoSilentError(f"servo {servo_id} did not answer a status read on {self.port_name}")
                    seen.append(hw[0])
                bits = seen[-1]
            return HardwareStatus(servo_id, bits, tables.error_names(bits, tables.DXL2_HW_ERROR_BITS),
                                  (data[0] | data[1] << 8) * m.voltage_unit_v, float(data[2]))
        bits = err & tables.DXL1_HARDWARE_MASK
        return HardwareStatus(servo_id, bits, tables.error_names(bits, tables.DXL1_ERROR_BITS),
                              data[0] * m.voltage_unit_v, float(data[1]))

    def _read_packet(self, servo_id: int, addr: int, size: int) -> bytes:
        """The SDK's readTx bytes: P2 FF FF FD 00 ID 07 00 02 addr size CRC; P1 FF FF ID 04 02 addr size checksum."""
        if self.protocol == tables.DXL2:
            body = bytes([0xFF, 0xFF, 0xFD, 0x00, servo_id, 7, 0, 0x02, addr & 0xFF, addr >> 8, size & 0xFF, size >> 8])
            c = crc16(body)
            return body + bytes((c & 0xFF, c >> 8))
        return checksum_read_packet(servo_id, addr, size)

    def reboot(self, servo_id: int) -> bool:
        if self.protocol != tables.DXL2:
            return False
        comm, _ = self._call(self.ph.reboot, self.port, servo_id)
        return self._ok(comm)

    # ---- timing
    def write_bytes_per_tick(self) -> int:
        n, size = len(self.ids), self._goal_reg.size
        return (14 + n * (1 + size)) if self.protocol == tables.DXL2 else (8 + n * (1 + size))

    def read_bytes_per_servo(self) -> int:
        size = self._pos_reg.size
        return (11 + size) if self.protocol == tables.DXL2 else (6 + size)

    def request_overhead_bytes(self) -> int:
        return 14 if self.protocol == tables.DXL2 else 7

    def request_bytes_per_servo(self) -> int:
        return 1 if self.protocol == tables.DXL2 else 3


def make_bus(port_name: str, *, protocol: float, baud: int, servos: Sequence, **kw) -> DynamixelBus:
    return DynamixelBus(port_name, protocol=protocol, baud=baud, servos=servos, **kw)
