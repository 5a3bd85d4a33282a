"""Real bases behind :class:`ropod.interface.WheelBase`: the CiA 402 drive profile apart from its
transport (:mod:`ropod.hardware.cia402`), CANopen drives (:mod:`ropod.hardware.canopen`) and their
simulated counterpart (:mod:`ropod.hardware.sim_drive`). docs/hardware.md says how to wire a robot."""
