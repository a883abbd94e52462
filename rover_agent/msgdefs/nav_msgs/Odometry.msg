# An estimate of a pose and velocity in free space: the pose in header.frame_id,
# the twist in child_frame_id.
Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
