# A command for a team mission's base pool (/teamsim/command).
# kind: recall mule explore image transfer goto cancel
string kind
# 0..100
uint8 priority
# the agent it is for ("" for every agent, where the kind allows it)
string agent
# mule: the agent whose pictures to carry
string target
# goto: the goal [m]
float64 x
float64 y
# cancel: the id of a command in the base's pool
string command
