"""``robodance check --port``: verify a bus without moving anything.

IDs and models, the limits stored in each servo against the profile, operating mode,
return delay, voltage against the servo's voltage limits, temperature against its
limit, hardware error flags, and (Linux, FTDI) the USB latency timer. Reads only,
except nothing: no register is written and torque is never touched.
"""

from __future__ import annotations

from dataclasses import dataclass

from robodance.errors import HardwareError, ProfileError
from robodance.hardware import calibration, tables
from robodance.hardware.joint_map import JointMap
from robodance.hardware.live import bus_check_message, latency_timer_ms, open_profile_bus, verify_bus
from robodance.robot.profile import RobotProfile
from robodance.types import Check


@dataclass(frozen=True)
class BusReport:
    port: str
    baud: int
    robot: str
    checks: tuple[Check, ...]

    @property
    def ok(self) -> bool:
        return all(c.status != "FAIL" for c in self.checks)

    def to_json(self) -> dict:
        return {"robot": self.robot, "port": self.port, "baud": self.baud, "ready": self.ok,
                "checks": [{"name": c.name, "status": c.status, "value": c.value, "limit": c.limit,
                            "bound": c.bound, **({"detail": c.detail} if c.detail else {})} for c in self.checks]}


def check_bus(profile: RobotProfile, port: str, *, baud: int | None = None, serial_factory=None, clock=None,
              calibration_path=None) -> BusReport:
    try:
        cal, cal_error = calibration.load_for(profile, calibration_path), None
    except ProfileError as e:
        # the bus is still checked (nothing moves), with the profile's offsets; the verdict is NOT READY
        cal, cal_error = None, e
    jm = JointMap.from_profile(profile, calibration_rad=cal.offsets_rad if cal else None)
    bus = open_profile_bus(profile, port, baud=baud, serial_factory=serial_factory, clock=clock, jmap=jm)
    checks: list[Check] = []
    bus.open()
    try:
        vb = verify_bus(bus, profile)
        msg = bus_check_message(vb, profile, bus)
        checks.append(Check("servos", "PASS" if vb.ok and not vb.unexpected else ("FAIL" if not vb.ok else "WARN"),
                            f"{len(vb.expected) - len(vb.missing)}/{len(vb.expected)} answer", None,
                            msg or "every expected ID answers with the expected model"))
        lt = latency_timer_ms(port)
        if lt is not None:
            checks.append(Check("usb latency timer", "PASS" if lt <= 1 else "WARN", f"{lt} ms", "1 ms",
                                "set it to 1 (udev rule ATTR{latency_timer}=\"1\") for fast reads" if lt > 1 else ""))
        if cal_error is not None:
            checks.append(Check("calibration", "FAIL", "unusable", None,
                                f"{cal_error} (the angles below use the profile's offsets)"))
        else:
            checks.append(Check("calibration", "PASS" if cal else "WARN", cal.source if cal else "none", None,
                                "" if cal else f"run 'robodance calibrate --port {port} --robot {profile.name}'"))
        present = set(vb.found) - set(vb.unexpected)
        for k, j in enumerate(profile.joints):
            i = j.servo_id
            if i not in present or any(w[0] == i for w in vb.wrong_model):
                continue
            m = bus.model_of(i)
            checks.extend(_servo_checks(bus, jm, k, j, m))
    finally:
        bus.close()
    return BusReport(port, bus.baud, profile.name, tuple(checks))


def _servo_checks(bus, jm: JointMap, k: int, j, m: tables.ServoModel) -> list[Check]:
    out = []
    name = f"servo {j.servo_id} {j.name}"
    s_lo, s_hi = sorted(jm.joint_to_servo_rad_one(k, q) for q in (j.min_rad, j.max_rad))
    lo_t, hi_t = int(m.rad_to_ticks(s_lo)), int(m.rad_to_ticks(s_hi))
    smin, smax = bus.read(j.servo_id, "min_position_limit"), bus.read(j.servo_id, "max_position_limit")
    if smin is None or smax is None:
        out.append(Check(f"{name} limits", "FAIL", "no reply", None, "the servo stopped answering"))
        return out
    if m.protocol in (tables.DXL1, tables.STS, tables.SCS) and smin == 0 and smax == 0:
        out.append(Check(f"{name} limits", "FAIL", "0..0", f"must contain {lo_t}..{hi_t}",
                         "angle limits 0/0 put the servo in wheel/multi-turn mode; set position mode"))
    elif smin > lo_t or smax < hi_t:
        out.append(Check(f"{name} limits", "FAIL", f"{smin}..{smax}", f"must contain {lo_t}..{hi_t}",
                         "ticks; the servo's stored limits cut into the profile's range (it would refuse goals); "
                         "widen them or tighten the profile"))
    else:
        out.append(Check(f"{name} limits", "PASS", f"{smin}..{smax}", f"must contain {lo_t}..{hi_t}", "ticks"))
    if m.protocol == tables.DXL2:
        mode = bus.read(j.servo_id, "operating_mode")
        out.append(Check(f"{name} mode", "PASS" if mode == 3 else ("WARN" if mode == 4 else "FAIL"), mode, "3",
                         "position mode" if mode == 3 else "play streams position mode (3)"))
    rd = bus.read(j.servo_id, "return_delay")
    if rd is not None and rd != 0:
        out.append(Check(f"{name} return delay", "WARN", f"{rd * 2} us", "0 us", "play sets it to the profile's value"))
    try:
        st = bus.read_status(j.servo_id)
    except HardwareError as e:
        out.append(Check(f"{name} status", "FAIL", "no reply", None, str(e)))
        return out
    out.append(Check(f"{name} errors", "FAIL" if st.error_bits else "PASS", ", ".join(st.errors) or "none", None,
                     "power-cycle or reboot the servo after fixing the cause" if st.error_bits else ""))
    vmin, vmax = bus.read(j.servo_id, "min_voltage_limit") if m.has("min_voltage_limit") else None, \
        bus.read(j.servo_id, "max_voltage_limit") if m.has("max_voltage_limit") else None
    if st.voltage_v is not None:
        if vmin is not None and vmax is not None:
            lo, hi = vmin * m.voltage_unit_v, vmax * m.voltage_unit_v
            ok = lo <= st.voltage_v <= hi
            out.append(Check(f"{name} voltage", "PASS" if ok else "FAIL", f"{st.voltage_v:.1f} V", f"{lo:.1f}..{hi:.1f} V",
                             "" if ok else "check the power supply"))
        else:
            out.append(Check(f"{name} voltage", "PASS", f"{st.voltage_v:.1f} V", None))
    if st.temperature_c is not None:
        lim = bus.read(j.servo_id, "temperature_limit") if m.has("temperature_limit") else None
        status = "PASS"
        if lim is not None and st.temperature_c >= lim:
            status = "FAIL"
        elif lim is not None and st.temperature_c >= lim - 10:
            status = "WARN"
        out.append(Check(f"{name} temperature", status, f"{st.temperature_c:.0f} C", None if lim is None else f"below {lim} C"))
    return out


def format_report(report: BusReport) -> str:
    lines = [f"bus check: robot {report.robot} on {report.port} at {report.baud} baud"]
    for c in report.checks:
        limit = "" if c.limit is None else f" [{c.limit}]"
        lines.append(f"  {c.status:4}  {c.name}: {c.value}{limit}" + (f" — {c.detail}" if c.detail else ""))
    n_fail = sum(c.status == "FAIL" for c in report.checks)
    n_warn = sum(c.status == "WARN" for c in report.checks)
    lines.append("READY" if report.ok else f"NOT READY: {n_fail} failed check(s)"
                 + (f", {n_warn} warning(s)" if n_warn else ""))
    return "\n".join(lines)

