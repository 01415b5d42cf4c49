"""voxplore hardware package: the real pneumatic robot and everything needed to drive it safely.

* `hardware.protocol`: the line protocol (see ``hardware/PROTOCOL.md``), re-exporting its parts
  `hardware.protocol_fields` (limits, units, tokens), `hardware.protocol_messages` (the message
  types) and `hardware.protocol_wire` (CRC, encode, decode, framing)
* `hardware.driver`: `RigDriver`, the pyserial driver (public API and its I/O thread), built on
  `hardware.link` (`RigLink`: handshake, heartbeat, STOP re-send, requests, recovery),
  `hardware.link_receiver` (`LinkReceiver`: what the device sends), `hardware.link_facts`
  (`LinkFacts`, `LinkCounters`: the shared link state), `hardware.driver_log` (`DriverLog`:
  samples, events, status snapshots) and `hardware.serial_port` (`RigPort`)
* `hardware.driver_types`: `RigConfig`, `RigStatus`, `RigEvent`, `LinkState`: its value types
* `hardware.body`: `RigBody`, the body contract (`reset` / `step` / `close`) on the rig
* `hardware.device_model`: `RigDevice`, the firmware and plant in Python on an injected clock
* `hardware.plant`: `RigPhysics` and the pressure and sensor laws of the emulated plant
* `hardware.emulator`: `EmulatedRig`, that device on a pseudo-terminal with fault injection
  (``python -m hardware.emulator``; its options, faults included: `hardware.emulator_cli`)
* `hardware.cli`: ``rig check PORT`` (``python -m hardware.cli check PORT``)
* `hardware.errors`: the typed errors
* ``hardware/firmware/voxplore_rig``: the Arduino sketch
"""
