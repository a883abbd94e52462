# A pose with a reference frame and time stamp.
Header header
Pose pose
