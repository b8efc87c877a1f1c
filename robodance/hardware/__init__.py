"""Live hardware: servo buses (Dynamixel, Feetech) on the vendor SDKs, an emulated bus
that speaks their wire protocols, the live stream with its safe stop, calibration.

Modules: tables (control tables), joint_map (joint rad <-> servo rad <-> ticks),
bus / dynamixel / feetech (drivers), sdk_fixes (the SDK workarounds, one place),
emulator (byte-level emulated bus, in-process or on a pty), live (verify, configure,
ramp, stream, stop), calibration, audio_out (song playback clock), files (atomic
writes). Nothing here is imported by ``import robodance``; the SDKs are imported
only when a bus is opened.
"""
