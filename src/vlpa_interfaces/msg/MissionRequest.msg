# A mission to plan: published on `mission_request`, turned into a `scene` by the pointing node.

string mission_id            # unique id, carried by every message of this mission
string instruction           # natural-language instruction
sensor_msgs/Image image      # the tile (rgb8 or bgr8); empty when image_path is given
string image_path            # path to the tile on the graph's host, used when image is empty
GeoReference georef          # tile geo-reference; empty (width_px 0): the image file's own
                             # (GeoTIFF tags, world file), which a given one must agree with
bool has_home                # false: home defaults to (10 %, 10 %) of the tile, as in the paper
float64 home_lat             # WGS-84 degrees, when has_home
float64 home_lon             # WGS-84 degrees, when has_home
bool has_home_alt            # true: home_alt_amsl_m is known (AMSL altitudes need it)
float64 home_alt_amsl_m      # home altitude above mean sea level, metres, when has_home_alt
bool override_options        # true: use `options` instead of what the instruction says
MissionOptions options
float64 max_flight_m         # > 0: the flight limit in metres (options.max_flight_m), over the
                             # instruction's or `options`'; 0: theirs
string output_dir            # where the bridge writes this mission's files; empty: its default
