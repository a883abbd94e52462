# A teacher's emergency stop: the server sends it past the delay line, at once.
time stamp
string reason
string issued_by
