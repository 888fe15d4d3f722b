# The state of one component.

# Levels, from fine to out of date.
byte OK=0
byte WARN=1
byte ERROR=2
byte STALE=3

byte level         # one of the levels above
string name        # what is reported on
string message     # the state in words
string hardware_id # unique id of the device reported on
KeyValue[] values  # the measurements behind the state
