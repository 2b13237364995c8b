# A set of grasps for one object, all in header.frame_id.

std_msgs/Header header
string request_id
Grasp[] grasps
