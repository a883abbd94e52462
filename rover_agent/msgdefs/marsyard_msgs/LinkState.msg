# The link as the server sees it (/marsyard/link, sent undelayed): both lines and what
# is in flight.
time stamp
LinkLine uplink
LinkLine downlink
InFlight[] in_flight
