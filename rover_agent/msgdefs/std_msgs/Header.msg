# Standard metadata for higher-level stamped data types.
# seq: consecutively increasing id; stamp: when the data was taken (secs, nsecs since the epoch);
# frame_id: the frame this data is associated with.
uint32 seq
time stamp
string frame_id
