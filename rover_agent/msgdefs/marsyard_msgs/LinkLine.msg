# One direction of the link: one-way delay [s], whether its window is open, when that
# next changes (zero: never), and its bandwidth [bit/s] (0: unlimited).
float64 delay_s
bool open
time next_change
float64 bandwidth_bps
