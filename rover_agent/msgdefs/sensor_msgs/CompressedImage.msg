# A compressed image: header.stamp is when it was taken, frame_id the camera's optical frame.
Header header
# "jpeg" or "png"
string format
# the compressed image
uint8[] data
