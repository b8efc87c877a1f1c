"""The ONE place where robodance works around defects of the vendor SDKs.

The SDKs themselves stay unmodified; we subclass or call them differently here, and
each workaround can be switched off through :data:`WORKAROUNDS` so a test can show
that it fails without it (tests/test_hw_sdk_fixes.py). servo-buses.md §5:

1. ``p2_tx_stuffing`` — dynamixel-sdk 3.8.4-4.1.0 ``Protocol2PacketHandler.txPacket``
   calls ``addStuffing()`` and discards its result when stuffing lengthens the packet,
   so an ``FF FF FD`` in the parameters goes out unstuffed with the old LEN. Our
   ``txPacket`` sends the stuffed packet.
2. ``p1_bulk_read`` — ``GroupBulkRead.txPacket`` passes a ``fast_option`` that
   ``Protocol1PacketHandler.bulkReadTx`` does not take (TypeError). We call
   ``bulkReadTx`` with the Protocol 1.0 arguments.
3. ``feetech_timeout`` — scservo_sdk's packet timeout (``tx*len + 2*16 + 2`` ms) is too
   tight for real adapters (gitee ftservo/SCServoSDK issue IBY2S6); we use
   huggingface/lerobot's ``tx*len + tx*3 + 50`` ms for setup transactions.
4. ``feetech_clear_rx`` — scservo_sdk's ``clearPort()`` (called before every
   instruction) only ``flush()``es TX, so a late reply to an earlier request is read
   as the answer to the next one (dynamixel-sdk 4.x resets RX there). Ours also calls
   ``reset_input_buffer()``.

Plus two things that are not SDK bugs but SDK behaviour we must control:
the port handler takes an injectable serial object and clock (tests, emulator), and
during streaming the packet timeout is ``tx*len + stream_margin_ms`` so a servo that
may be absent never stalls the control loop for the SDK's ~34 ms (§5.3).
"""

from __future__ import annotations

import os
import serial

WORKAROUNDS = {"p2_tx_stuffing": True, "p1_bulk_read": True, "feetech_timeout": True, "feetech_clear_rx": True}

SETUP = "setup"
STREAM = "stream"


def is_pseudo_terminal(port: str | int) -> bool:
    """True for a Unix98 pseudo-terminal (``robodance emulate`` serves one; Linux character majors
    136-143), given its path or an open descriptor. Its data is moved by a normal-priority kernel
    worker, which a SCHED_FIFO loop delays: measured here, the 20 position replies of a sync read
    came back with p99 8.8 ms to a normal-priority reader and 50 ms to a real-time one."""
    import stat

    try:
        st = os.stat(port)
        return stat.S_ISCHR(st.st_mode) and 136 <= os.major(st.st_rdev) <= 143
    except (OSError, AttributeError, ValueError):
        return False


def make_port_handler(sdk_port_handler_cls, port_name: str, *, serial_factory=None, clock=None,
                      feetech: bool, stream_margin_ms: float = 3.0):
    """An instance of a subclass of the SDK's ``PortHandler``.

    serial_factory(port_name, baud) -> a pyserial-like object (default: serial.Serial
    with ``timeout=0``, as the SDK opens it). clock: an object with ``now_s()``
    (default: the SDK's own ``time.time``). ``handler.timeout_mode`` is SETUP or STREAM.
    """

    class RobodancePortHandler(sdk_port_handler_cls):
        timeout_mode = SETUP
        _rx_back = b""                               # bytes read ahead and given back (unread)

        def readPort(self, length):                  # noqa: N802
            back = self._rx_back
            if not back:
                return self.ser.read(length)
            out, self._rx_back = back[:length], back[length:]
            if len(out) < length:
                out += self.ser.read(length - len(out))
            return out

        def unread(self, data: bytes) -> None:
            """Give bytes back: the next readPort returns them first (as if still in the RX buffer)."""
            self._rx_back = bytes(data) + self._rx_back

        def setupPort(self, cflag_baud):             # noqa: N802 (SDK name)
            if self.is_open:
                self.closePort()
            if serial_factory is not None:
                self.ser = serial_factory(self.port_name, self.baudrate)
                self.ser.baudrate = self.baudrate          # as serial.Serial would be (the emulator checks it)
            else:
                # exclusive (a POSIX flock; Windows ports are exclusive already): a second program
                # opening the port mid-dance (another robodance, a serial monitor) stole the servos'
                # replies and ended the dance as "port failed", without the safe stop
                kw = {"exclusive": True} if os.name == "posix" else {}
                self.ser = serial.Serial(port=self.port_name, baudrate=self.baudrate,
                                         bytesize=serial.EIGHTBITS, timeout=0, **kw)
                self._excl = False
                if os.name == "posix" and not is_pseudo_terminal(self.ser.fileno()):
                    # the flock binds only programs that ask for it (another robodance); TIOCEXCL
                    # makes the kernel refuse other opens (EBUSY) by serial monitors too (not root's).
                    # It is a flag of the kernel's tty, not of this file, and outlives it while the
                    # other end stays open: never on a pseudo-terminal (the emulator, socat bridges
                    # hold both ends: every later run was "in use"), and cleared again on close.
                    try:
                        import fcntl
                        import termios

                        fcntl.ioctl(self.ser.fileno(), termios.TIOCEXCL)
                        self._excl = True
                    except (OSError, AttributeError, ValueError):
                        pass
            self.is_open = True
            self.ser.reset_input_buffer()
            self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
            return True

        def closePort(self):                         # noqa: N802 (SDK name)
            if getattr(self, "_excl", False):
                self._excl = False
                try:
                    import fcntl
                    import termios

                    fcntl.ioctl(self.ser.fileno(), termios.TIOCNXCL)
                except (OSError, AttributeError, ValueError):
                    pass
            super().closePort()

        if clock is not None:
            def getCurrentTime(self):                # noqa: N802
                return clock.now_s() * 1000.0

        def setPacketTimeout(self, packet_length):   # noqa: N802
            self.packet_start_time = self.getCurrentTime()
            tx = self.tx_time_per_byte
            if self.timeout_mode == STREAM:
                self.packet_timeout = tx * packet_length + stream_margin_ms
            elif feetech and WORKAROUNDS["feetech_timeout"]:
                self.packet_timeout = tx * packet_length + tx * 3.0 + 50.0
            else:
                super().setPacketTimeout(packet_length)

        if feetech:
            def clearPort(self):                     # noqa: N802
                if WORKAROUNDS["feetech_clear_rx"]:
                    self._rx_back = b""
                    self.ser.reset_input_buffer()
                self.ser.flush()
        else:
            def clearPort(self):                     # noqa: N802
                self._rx_back = b""                  # dynamixel-sdk 4.x resets RX here
                super().clearPort()

        def recover(self):
            """After an exception mid-transaction: free the busy flag and drop stale RX."""
            self.is_using = False
            self._rx_back = b""
            try:
                self.ser.reset_input_buffer()
            except Exception:                        # the port may be gone; callers handle that
                pass

    return RobodancePortHandler(port_name)


def protocol2_packet_handler():
    """A Protocol 2.0 packet handler whose txPacket sends correctly stuffed packets."""
    from dynamixel_sdk import protocol2_packet_handler as p2
    from dynamixel_sdk.robotis_def import COMM_PORT_BUSY, COMM_SUCCESS, COMM_TX_ERROR, COMM_TX_FAIL

    class StuffingProtocol2PacketHandler(p2.Protocol2PacketHandler):
        def txPacket(self, port, txpacket):          # noqa: N802
            if not WORKAROUNDS["p2_tx_stuffing"]:
                return super().txPacket(port, txpacket)
            if port.is_using:
                return COMM_PORT_BUSY
            port.is_using = True
            stuffed = self.addStuffing(txpacket)     # returns the (possibly longer) packet
            if stuffed is not txpacket:
                txpacket[:] = stuffed                # the SDK drops this result: keep it
            total = (txpacket[p2.PKT_LENGTH_L] | (txpacket[p2.PKT_LENGTH_H] << 8)) + 7
            if total > p2.TXPACKET_MAX_LEN:
                port.is_using = False
                return COMM_TX_ERROR
            del txpacket[total:]
            txpacket[0:4] = [0xFF, 0xFF, 0xFD, 0x00]
            crc = self.updateCRC(0, txpacket, total - 2)
            txpacket[total - 2] = crc & 0xFF
            txpacket[total - 1] = (crc >> 8) & 0xFF
            port.clearPort()
            if port.writePort(txpacket) != total:
                port.is_using = False
                return COMM_TX_FAIL
            return COMM_SUCCESS

    return StuffingProtocol2PacketHandler()


def bulk_read_tx(group) -> int:
    """Send a GroupBulkRead's request; on Protocol 1.0 with the argument list P1 takes."""
    if group.ph.getProtocolVersion() == 1.0 and WORKAROUNDS["p1_bulk_read"]:
        if not group.data_dict:
            from dynamixel_sdk.robotis_def import COMM_NOT_AVAILABLE

            return COMM_NOT_AVAILABLE
        if group.is_param_changed or not group.param:
            group.makeParam()
        return group.ph.bulkReadTx(group.port, group.param, len(group.data_dict) * 3)
    return group.txPacket()
