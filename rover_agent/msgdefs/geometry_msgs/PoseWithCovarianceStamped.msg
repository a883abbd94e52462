# An estimated pose with a reference frame and time stamp.
Header header
PoseWithCovariance pose
