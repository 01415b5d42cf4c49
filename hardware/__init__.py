"""voxplore hardware package: the real pneumatic robot and everything needed to drive it safely.

* `hardware.protocol`: the line protocol (see ``hardware/PROTOCOL.md``)
* `hardware.driver`: `RigDriver`, the pyserial driver (I/O thread, handshake, recovery, e-stop)
* `hardware.driver_types`: `RigConfig`, `RigStatus`, `RigEvent`, `LinkState`: its value types
* `hardware.body`: `RigBody`, the body contract (`reset` / `step` / `close`) on the rig
* `hardware.device_model`: `RigDevice`, the firmware and plant in Python on an injected clock
* `hardware.emulator`: `EmulatedRig`, that device on a pseudo-terminal with fault injection
  (``python -m hardware.emulator``)
* `hardware.cli`: ``rig check PORT`` (``python -m hardware.cli check PORT``)
* `hardware.errors`: the typed errors
* ``hardware/firmware/voxplore_rig``: the Arduino sketch
"""
