# A pose in the plane: x, y [m] and heading theta [rad, counter-clockwise from x].
float64 x
float64 y
float64 theta
