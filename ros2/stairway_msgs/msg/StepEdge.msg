# One step edge (a nosing) of a stairway, in the map frame, lowest first.
geometry_msgs/Point start
geometry_msgs/Point end
# Covariance of each end's position [m^2], row-major 3 x 3 in the map frame:
# along the ascent from the step depth's error, across the flight from half
# the width's, and up from the step height's.
float64[9] start_covariance
float64[9] end_covariance
