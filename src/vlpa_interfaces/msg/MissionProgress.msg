# Where the vehicle is in its mission, on `mission/progress`.
# Items are numbered as the rows of the mission's .waypoints file: 0 is home, 1 the first flight
# item (the take-off), item_count the last, whatever the firmware's own numbering (ArduPilot's
# seq is the row; PX4's seq is the row - 1).

std_msgs/Header header
string mission_id            # the mission last uploaded and verified (empty: none)
uint16 current_seq           # MISSION_CURRENT: the row being flown (0: home, not started)
int32 last_reached_seq       # MISSION_ITEM_REACHED: last row reached, -1 before the first
uint32 item_count            # flight items of that mission, home excluded

# By target and distance (vlpa_bridge/progress.py). A mission uploaded from a file names no
# targets: the target fields stay empty and next_target is -1.
uint32[] targets_done        # indices into the route's targets (Route.targets), in the order flown
int32 next_target            # index into Route.targets of the target flown to now; -1: none left
uint32 target_count          # targets the mission visits
float64 distance_flown_m     # along the planned lines and orbits, up to where the vehicle is
float64 distance_remaining_m # from there to the mission's end
float64 time_remaining_s     # distance_remaining_m at the bridge's cruise_speed_m_s; NaN: unknown
