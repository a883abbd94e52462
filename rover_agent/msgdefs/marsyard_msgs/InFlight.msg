# A message on its way: its id, topic, direction ("up" or "down") and due time.
string id
string topic
string direction
time due
