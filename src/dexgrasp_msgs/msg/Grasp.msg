# One grasp of one hand. Geometry is stamped in the frame of the input cloud.

uint32 id
string hand_name                      # ezgripper, barrett, robotiq_3finger, allegro, shadowhand
uint8 hand_class                      # paper order: 0 EZGripper, 1 Barrett, 2 Robotiq-3F, 3 Allegro, 4 ShadowHand
geometry_msgs/PoseStamped pose        # pose of the hand's base link (URDF root after the virtual joints)
sensor_msgs/JointState posture        # the hand's own joints, URDF names, radians
sensor_msgs/JointState pregrasp_posture  # the same joints opened, for the approach
GraspQuality quality
