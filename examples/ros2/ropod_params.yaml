# ROS 2 parameters of the ropod node (ropod ros2 --config this-file, or
# --ros-args --params-file this-file). Every field of a ropod config file is a
# parameter named by its path; what is left out keeps the thesis presets.
# `ros2 param describe /ropod <name>` shows each one's unit, range and rule.
/**:
  ros__parameters:
    law: impedance                 # impedance | admittance | force-feedback | rejection | off
    dt: 0.001                      # control period, s (1 kHz)
    observer:
      bandwidth_hz: 1.0            # corner of the disturbance observer's Q, Hz
    nominal:                       # the model the observer and the law use (Table III)
      x: {mass: 33.0, damping: 1.3795, coulomb: 26.3055}
      y: {mass: 33.0, damping: 0.7479, coulomb: 25.7372}
      phi: {mass: 0.669, damping: 0.0955, coulomb: 4.6126}
    desired:                       # what the person should feel (Table IV)
      x: {mass: 18.0, damping: 1.5, coulomb: 5.0}
      y: {mass: 18.0, damping: 1.5, coulomb: 5.0}
      phi: {mass: 0.3, damping: 0.05, coulomb: 0.9}
    speed_fade: [0.75, 1.25]       # m/s between which the aid fades out ("off": none)
    accel_limit: 0.5               # m/s^2 the observer uses at most ("off": none)
    runtime:
      drive_timeout: 0.02          # s: the drives' watchdog
      realtime: true               # pin the loop, SCHED_FIFO where permitted
    ros:
      publish_rate_hz: 100.0       # wrench_estimate, wrench_command, odom, joint_states
      diagnostics_rate_hz: 1.0     # /diagnostics
      cmd_vel_timeout: 0.5         # s without cmd_vel: zero reference
      base_frame: base_link
      odom_frame: odom
