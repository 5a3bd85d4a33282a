"""Real bases behind :class:`ropod.interface.WheelBase`: the CiA 402 drive profile apart from its
transport (:mod:`ropod.hardware.cia402`), CANopen drives (:mod:`ropod.hardware.canopen`), their
simulated counterpart (:mod:`ropod.hardware.sim_drive`), the whole stack on one bus in the process
(:mod:`ropod.hardware.canopen_sim`) and the bus's traffic (:mod:`ropod.hardware.bus_traffic`).
docs/hardware.md says how to wire a robot."""
