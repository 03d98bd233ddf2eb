# What perception understood: published latched on `scene`, consumed by the TSP node.

std_msgs/Header header       # stamp of creation; frame_id "map"
string mission_id
string instruction
GeoReference georef          # the one used: the request's, or the image file's own
sensor_msgs/NavSatFix home   # take-off point; altitude AMSL, NaN when unknown (AMSL
                             # missions need it, see the bridge's home_alt_amsl_m)
PointedObject[] targets      # objects to visit
PointedObject[] obstacles    # objects to avoid (with regions where known)
MissionOptions options
string output_dir            # carried from the request
string[] understood          # what the instruction was understood as, with the words it came from
string[] warnings            # what was adjusted or ignored (e.g. words not understood)
ErrorCode error              # not SUCCESS: perception failed and the rest is meaningless
