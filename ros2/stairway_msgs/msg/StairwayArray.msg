# Every stairway a robot (or the fleet) knows of.
std_msgs/Header header
# Who publishes it.
string robot_id
Stairway[] stairways
