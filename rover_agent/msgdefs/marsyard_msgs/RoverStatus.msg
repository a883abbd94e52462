# The rover's health, once a second.
time stamp
float64 battery_voltage
# 0..100
float64 battery_percentage
# ok warning error
string health
string health_message
bool localized
string active_command_id
PoolEntry[] pool
