# What the instruction asks of the flight, independent of where the targets are.

uint8 ALTITUDE_RELATIVE=0  # metres above the home / take-off point (MAV_FRAME_GLOBAL_RELATIVE_ALT)
uint8 ALTITUDE_AMSL=1      # metres above mean sea level (MAV_FRAME_GLOBAL)

float64 altitude_m           # cruise altitude, in altitude_frame
uint8 altitude_frame         # ALTITUDE_RELATIVE or ALTITUDE_AMSL
float64 takeoff_altitude_m   # take-off altitude, in altitude_frame (0: same as altitude_m)
bool fly_around              # true: orbit every target (NAV_LOITER_TURNS); false: fly over it
float64 orbit_radius_m       # orbit radius when fly_around
float64 orbit_turns          # orbit turns when fly_around
bool return_home             # the mission ends at home: the route gets a planned (obstacle-free)
                             # return leg whatever the ordering, then RTL unless land
bool land                    # land at the end (NAV_LAND) instead of RTL: at home, so it implies
                             # return_home, unless land_at_last_target
bool land_at_last_target     # with land, only when the instruction asks ("land there"): land at
                             # the last target, not at home; nothing checks that spot (a roof?)
float64 max_flight_m         # longest flight, metres: every leg as flown (take-off to the return
                             # home) plus every orbit (2 pi r x turns). > 0: the targets are split
                             # into sorties, closed flights from home each within it (a mission
                             # with a limit always returns home); 0: no limit, one flight
