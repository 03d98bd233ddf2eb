# State of the bridge's mission handling, latched on `mission/status`.

uint8 STATE_IDLE=0
uint8 STATE_FILES_WRITTEN=1  # the mission files exist; nothing was sent to a vehicle
uint8 STATE_UPLOADING=2
uint8 STATE_UPLOADED=3       # the vehicle accepted the mission and the readback matched
uint8 STATE_ACTIVE=4         # the vehicle flies the mission
uint8 STATE_FAILED=5         # see error

std_msgs/Header header
string mission_id
uint8 state
bool link_up                 # a vehicle heartbeat was heard within the link timeout
uint32 item_count            # mission items, home excluded (of sortie `sortie`)
string plan_file             # QGroundControl .plan written for this mission (empty: none); with
                             # several sorties, sortie `sortie`'s
string waypoints_file        # QGC WPL 110 .waypoints written for this mission (empty: none), ditto
uint32 sortie                # the sortie (Route.sortie_starts) this status is about, 1-based;
                             # 0: a file uploaded by name
string[] sortie_plan_files   # every sortie's .plan, in order (one flight: [plan_file])
string[] sortie_waypoints_files  # every sortie's .waypoints, in order
uint32[] sortie_item_counts  # every sortie's mission items, home excluded
ErrorCode error
