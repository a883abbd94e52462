# One step of a script, expanded: 0-based index, 1-based source line, operation, arguments.
# op: forward back turn goto face speed wait capture scan
# args: forward/back [distance m], turn [angle deg, left +], goto [x m, y m],
#   face [heading deg], speed [m/s], wait [s], capture/scan []
uint32 index
uint32 line
string op
float64[] args
# capture's camera ("" for the rover's own)
string camera
