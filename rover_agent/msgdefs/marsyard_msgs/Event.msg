# Something the rover did. Events are durable: never thinned, never dropped.
# kind: script_started script_done script_failed step_started step_done step_failed
#   pool_changed refused emergency_stop capture
#   (a team simulation adds mission_started mission_phase mission_done
#   simulation_restarted simulation_failed)
string kind
string command_id
# the 0-based step index (-1: not about a step), the script line (0: none)
int32 step
uint32 line
string message
# after pool_changed: pending active preempted complete cancelled ("" otherwise)
string status
uint8 priority
time stamp
# the camera of a capture ("" otherwise)
string camera
# the rover's own best pose at the event: the localizer's when localized, else odometry's
# (zeros when unknown)
geometry_msgs/Pose2D pose
