# An emergency stop raised by the node's own reflex, or cleared by a reset:
# haptic-proto's EmergencyEvent, published on <ns>/emergency.

std_msgs/Header header
uint64 seq

string state                  # raised or cleared
string cause                  # force, force_rate or sensor_fault
string detail                 # the force, the rate, or which sensor failed how
string reset_by               # for a clear: who reset it (empty otherwise)
string reset_reason           # for a clear: why
