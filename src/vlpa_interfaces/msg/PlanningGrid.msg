# The planners' obstacle grid of one mission (vlpa_planning.grid.ObstacleGrid), built once by the
# tsp node and carried on `route/ordered`, so the astar node refines on the grid the order was
# made on instead of building it again. Empty (rows 0) on every other message.

float64 cell_px              # cell size, tile pixels
float64 safety_margin_m      # the grid parameters it was built with: a stage whose own differ
float64 obstacle_radius_px   # builds its grid itself
uint32 width_px              # the pixels it spans: the tile's, more when it reaches a home off
uint32 height_px             # the image
float64 offset_x_px          # tile pixel (x, y) is (x + offset_x_px, y + offset_y_px) on it
float64 offset_y_px
uint32 rows
uint32 cols
uint8[] occupied             # numpy.packbits of the row-major occupancy, row 0 at the image top
