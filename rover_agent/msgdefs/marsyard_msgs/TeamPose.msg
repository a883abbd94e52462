# An agent's pose on the floor: x, y [m], heading [rad, counter-clockwise from x].
float64 x
float64 y
float64 heading
