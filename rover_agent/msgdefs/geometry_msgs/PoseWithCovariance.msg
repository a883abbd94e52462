# A pose with its uncertainty: the 6x6 covariance, row-major, of
# (x, y, z, rotation about x, rotation about y, rotation about z) [m^2, rad^2].
Pose pose
float64[36] covariance
