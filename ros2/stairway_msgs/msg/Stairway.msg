# A stairway: an inclined plane in its bounding box, with its steps, in the map frame.
# SI units throughout: metres and radians. A standard error is NaN where unknown.

# Stable within one run of one robot.
uint32 id
# Detector observations aggregated.
uint32 observations
# Bounding-box centre, and its size: height (the rise), width, depth (the run).
geometry_msgs/Point centroid
float64 height_m
float64 width_m
float64 depth_m
# Direction of ascent from the map's x axis, and the slope.
float64 yaw_rad
float64 pitch_rad
float64 step_height_m
float64 step_depth_m
uint32 step_count
# Foot of the flight (on its floor) and head.
geometry_msgs/Point bottom
geometry_msgs/Point top
float64 step_height_std_error_m
float64 step_depth_std_error_m
float64 width_std_error_m
float64 pitch_std_error_rad
# Whether the estimates are stable over the last refits.
bool converged
# What was seen of the flight: the floor before its first riser (the foot), a landing or floor
# beyond its last nosing (the head), and how many of its two side ends (0, 1 or 2). Without
# the head, the flight may go on beyond step_count; without both sides, width_m is a lower bound.
bool seen_foot
bool seen_head
uint8 seen_sides
# Where it was seen from: "below" (its foot's floor), "above" (its head's) or "both".
string seen_from
# The mapped floors at its foot and head; -1 where none is mapped yet.
int32 bottom_floor
int32 top_floor
StepEdge[] edges
# The robots whose observations it holds.
string[] contributing_robots
