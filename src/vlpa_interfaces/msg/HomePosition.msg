# The vehicle's home as it reports it (MAVLink HOME_POSITION): latched on `vehicle/home` by the
# bridge, used by missions whose home_source is "vehicle".

std_msgs/Header header
float64 latitude             # WGS-84 degrees
float64 longitude            # WGS-84 degrees
float64 altitude_amsl_m      # above mean sea level, metres (HOME_POSITION.altitude)
