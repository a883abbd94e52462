# A team simulation's state (/teamsim/state), once per snapshot. Its JSON form also carries the
# agents' grids, the radio links, the base's pool and the history the run page draws; this
# definition names the parts a plot or raw-message panel shows (the rest is left out of the
# cbor and cbor-raw forms).
time stamp
int32 run_id
# simulated time [s] and how much faster than real time it runs
float64 time_s
float64 speed
# the case of the dissertation it plays ("1", "2", "3")
string case
int64 seed
bool done
string end_reason
int32 restarts
# the grids' cell size [m]
float64 resolution_m
TeamAgent[] agents
TeamProgress progress
