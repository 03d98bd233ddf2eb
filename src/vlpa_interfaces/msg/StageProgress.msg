# How far a long stage is with one mission: the pointing node publishes it on `scene/progress`
# after each window of an area (volatile, reliable); the mission node turns it into action
# feedback and counts it as news from the stage (stage_timeout_s).

std_msgs/Header header
string mission_id
string stage                 # "perception"
uint32 done                  # steps done (windows pointed at)
uint32 total                 # steps in all
string message
