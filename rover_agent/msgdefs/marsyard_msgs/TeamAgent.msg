# One agent of a team simulation: a base, a ground rover or a drone.
string name
# base, ugv, uav
string kind
TeamPose pose
# battery left (0..1), storage used and its capacity [MB]
float64 battery
float64 storage_mb
float64 storage_capacity_mb
# fractions of the floor it knows and has imaged (0..1)
float64 occupancy_known
float64 imaged
