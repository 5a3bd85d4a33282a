"""The node's services: the mode of the controller and the quick mass identification.

=================================  ==================  ==========================================
service                            type                does
=================================  ==================  ==========================================
``~/set_mode/compliant``           std_srvs/Trigger    the configured law, cmd_vel its reference
``~/set_mode/reference_only``      std_srvs/Trigger    no assistance (desired = nominal dynamics),
                                                       cmd_vel still the law's reference
``~/set_mode/safe``                std_srvs/Trigger    the controller's safe state (requested by the
                                                       operator): zero wheel forces, drives enabled
``~/identify``                     std_srvs/SetBool    quick mass procedure (Section VII) on every
                                                       axis; ``data: true`` also applies the fit
                                                       (the nominal.* parameters). On castor
                                                       drives the per-drive procedure: each
                                                       wheel's friction (wheel_nominal.*)
``~/sim/lose_base`` (sim only)     std_srvs/Trigger    the simulated base stops answering
``~/sim/undock`` (sim only)        std_srvs/Trigger    the config file's cart comes off the simulated
                                                       base (the mass check's case)
=================================  ==================  ==========================================

The modes act while the node is active (the lifecycle's transitions stay the
only way to start and stop the loop); identification only while it is
inactive (configured, the loop not running): it moves the base itself. The
reply's ``message`` says what was done or why not; identify's is the fit as
JSON (units in the keys).
"""

from __future__ import annotations

from std_srvs.srv import SetBool, Trigger

# the time the quick mass procedure may take, s: on the simulated base its 42 s of procedure
# took 9.9 s through the service (measured, loaded machine); the executor serves nothing else meanwhile
IDENTIFY_TIMEOUT = 300.0


def create_services(node) -> list:
    """The services of ``node`` (a :class:`ropod.ros2.node.CompliantBaseNode`)."""
    services = []
    for mode in ("compliant", "reference-only", "safe"):
        def set_mode(request, response, mode=mode):
            response.success, response.message = node.set_mode(mode)
            return response
        services.append(node.create_service(Trigger, f"~/set_mode/{mode.replace('-', '_')}", set_mode))

    def identify(request, response):
        response.success, response.message = node.identify(bool(request.data))
        return response
    services.append(node.create_service(SetBool, "~/identify", identify))
    if node.base == "sim":
        def lose_base(request, response):
            response.success, response.message = node.lose_base()
            return response
        services.append(node.create_service(Trigger, "~/sim/lose_base", lose_base))

        def undock(request, response):
            response.success, response.message = node.undock()
            return response
        services.append(node.create_service(Trigger, "~/sim/undock", undock))
    return services


__all__ = ["IDENTIFY_TIMEOUT", "create_services"]
