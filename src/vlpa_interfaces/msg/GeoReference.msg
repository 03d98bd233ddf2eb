# Maps tile pixels (x right, y down, origin at the top-left corner of the top-left pixel) to
# WGS-84 latitude/longitude. Two kinds, told apart by `crs`:
#
# crs empty (corners): linear in the tile between the corners:
#   lon = nw_lon + (x / width_px) * (se_lon - nw_lon)
#   lat = nw_lat - (y / height_px) * (nw_lat - se_lat)
#
# crs set (a georeferenced raster: GeoTIFF, world file): an affine map into that CRS, then the
# CRS's own conversion to WGS-84 (never a linear lat/lon interpolation):
#   X = transform[0] + transform[1] * x + transform[2] * y
#   Y = transform[3] + transform[4] * x + transform[5] * y
# `transform` is GDAL's GeoTransform, in the CRS's units (metres for UTM and web mercator,
# degrees for EPSG:4326), X the easting or longitude and Y the northing or latitude whatever the
# CRS's declared axis order. The corners then hold the footprint's WGS-84 bounding box (north,
# west, south, east), for consumers that need an extent only (geofence, map view); pixels must
# not be mapped through them.

float64 nw_lat   # north-west (top-left) corner latitude, degrees
float64 nw_lon   # north-west (top-left) corner longitude, degrees
float64 se_lat   # south-east (bottom-right) corner latitude, degrees
float64 se_lon   # south-east (bottom-right) corner longitude, degrees
uint32 width_px  # tile width in pixels
uint32 height_px # tile height in pixels

# What pyproj reads: an authority code ('EPSG:32616'), WKT or a PROJ string. Replaces the
# reserved has_affine/affine fields of earlier versions (never produced nor accepted): a rotated
# or sheared tile in degrees is crs 'EPSG:4326' with its transform.
string crs
float64[6] transform
