# A route over the scene's targets: `route/ordered` (TSP, straight or estimated legs) and
# `route/refined` (A*, obstacle-free legs). Both latched.

std_msgs/Header header       # frame_id "map"
string mission_id
GeoReference georef
sensor_msgs/NavSatFix home   # altitude AMSL, NaN when unknown (as the scene's)
PointedObject[] targets      # the scene's targets, in the scene's order (positions may have been
                             # moved out of obstacles: see warnings)
PointedObject[] obstacles    # the scene's obstacles, so later stages can rebuild the grid
PlanningGrid grid            # route/ordered: the grid it was ordered on (empty elsewhere)
uint32[] order               # visiting order: indices into targets
bool closed                  # true: the route returns home
nav_msgs/Path path           # the flown path in "map" (ENU metres, origin at home), home first
                             # (and last when closed); z = cruise altitude in options' frame
uint32[] target_pose_index   # for each entry of `order`, the index in path.poses of that target
float64[] leg_lengths_m      # true WGS-84 length of each leg (home -> first, ..., last -> home),
                             # sortie after sortie
float64 length_m             # sum of leg_lengths_m
uint32[] sortie_starts       # the flights (sorties), each from home back home within
                             # options.max_flight_m: the index in `order` of each one's first
                             # target, ascending from 0; [0]: one flight (empty: failed)
uint32[] sortie_pose_starts  # per sortie, the index in path.poses of its take-off (home) pose:
                             # sortie k flies the poses from it to the next sortie's (shared),
                             # the last sortie to the end of the path
float64[] sortie_lengths_m   # per sortie, what max_flight_m bounds: its legs (as leg_lengths_m:
                             # straight in route/ordered, flown in route/refined) plus its orbits
                             # (2 pi r x turns per target when options.fly_around)
float64 planning_time_s      # time this stage took
float64[] orbit_radii_m       # with options.fly_around: each visited target's orbit radius (entry
                             # k for order[k]): the options' radius where its circle is clear of
                             # obstacles, smaller where not, 0: flown over; empty: the options'
MissionOptions options
string output_dir
string replanned_from        # the mission this route re-plans in flight (mission/replan): it
                             # starts where the vehicle was, and the bridge never auto-uploads
                             # it; empty: planned from home
string[] warnings
ErrorCode error              # not SUCCESS: this or an earlier stage failed
