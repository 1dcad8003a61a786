# One robot's verdict on one stairway.
string robot
uint32 stairway
# Whether its planner may use the stairway.
bool ok
# Probability of being within every limit.
float64 probability
# Cost of the traversal, in metres of floor; NaN where refused.
float64 cost
# Why not, or what is uncertain, each with its margin.
string[] reasons
