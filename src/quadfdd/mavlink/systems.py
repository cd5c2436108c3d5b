"""Which MAVLink packets belong to one vehicle: its system id, and only its autopilot component.

A link or a telemetry log may carry several vehicles (system ids) and, per vehicle, several
components: the autopilot, and a gimbal, a camera or a companion computer that may send messages of
the same types (a gimbal's ATTITUDE is the gimbal's attitude, not the vehicle's). A component is the
**autopilot** when its HEARTBEAT names an autopilot (``autopilot`` is not MAV_AUTOPILOT_INVALID) and
it is not a ground station; a component that sent no HEARTBEAT counts as the autopilot only under
MAV_COMP_ID_AUTOPILOT1 (1).
"""

from __future__ import annotations

MAV_COMP_ID_AUTOPILOT1 = 1
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
#: a HEARTBEAT of these vehicle types is not an autopilot even when it names one (gimbal, camera, ...)
NOT_VEHICLE_TYPES = frozenset({6, 18, 26, 30, 31})  # GCS, ONBOARD_CONTROLLER, GIMBAL, CAMERA, CHARGING_STATION


def heartbeat_is_autopilot(mav_type: int, autopilot: int) -> bool:
    """Whether a HEARTBEAT with these ``type`` and ``autopilot`` fields comes from a vehicle's autopilot."""
    return autopilot != MAV_AUTOPILOT_INVALID and mav_type not in NOT_VEHICLE_TYPES


def is_autopilot_component(component: int, heartbeat=None) -> bool:
    """Whether `component` is its system's autopilot; `heartbeat` is ``(type, autopilot)`` of its
    last HEARTBEAT, or None when it sent none."""
    if heartbeat is None:
        return component == MAV_COMP_ID_AUTOPILOT1
    return heartbeat_is_autopilot(*heartbeat)
