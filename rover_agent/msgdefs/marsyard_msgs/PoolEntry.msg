# One command of the rover's pool.
string command_id
# "script", "teleop", ...
string kind
# 0..100
uint8 priority
# pending active preempted complete cancelled
string status
