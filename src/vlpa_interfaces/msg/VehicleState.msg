# The vehicle as its HEARTBEAT and MISSION_CURRENT tell it, latched on `vehicle/state`, published
# when any field but the stamp changes.

std_msgs/Header header
bool link_up                 # a heartbeat was heard within the link timeout
uint8 autopilot              # HEARTBEAT MAV_AUTOPILOT (3: ArduPilot, 12: PX4)
uint8 vehicle_type           # HEARTBEAT MAV_TYPE (1: fixed wing, 2: quadrotor, 10: rover, ...)
bool armed                   # MAV_MODE_FLAG_SAFETY_ARMED of the HEARTBEAT's base_mode
string mode                  # flight mode by name (pymavlink's mapping: AUTO, GUIDED, MISSION...)
uint8 system_status          # HEARTBEAT MAV_STATE (3: standby, 4: active, ...)
uint16 current_seq           # the waypoints row being flown, as on mission/progress (0: none)
uint8 mission_state          # MISSION_CURRENT mission_state: MISSION_STATE_* (0: unknown)
