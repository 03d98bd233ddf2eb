# An obstacle given on the ground, not found on a tile (mission/replan): a polygon of WGS-84
# vertices, or a circle (one vertex, its centre, and radius_m).

string label                 # what it is, e.g. "crane", "no-fly zone" (empty: "obstacle")
float64[] latitudes          # vertex latitudes, degrees: 3 or more for a polygon, 1 for a circle
float64[] longitudes         # vertex longitudes, degrees, as many as latitudes
float64 radius_m             # a circle's radius, metres (> 0); 0 for a polygon
