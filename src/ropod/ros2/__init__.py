"""ropod as a ROS 2 lifecycle node (the optional extra ``ropod[ros]``): docs/ros2.md.

:mod:`.node` (the lifecycle and the loop around the executor), :mod:`.parameters`
(the config schema as ROS parameters), :mod:`.topics` (what is published and
subscribed), :mod:`.services` (mode, identification), :mod:`.bridge` (the 1 kHz
runtime in its own process), :mod:`.queue` (the state queue out of it),
:mod:`.bases` (the simulated base's world control, a body-axis view for
identification). Importing this package does not import rclpy; its modules do.
"""
