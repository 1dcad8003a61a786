std_msgs/Header header
Verdict[] verdicts
