# One grasp of one hand. Geometry is stamped in the frame of the input cloud.

uint32 id
string hand_name                      # ezgripper, barrett, robotiq_3finger, allegro, shadowhand
uint8 hand_class                      # paper order: 0 EZGripper, 1 Barrett, 2 Robotiq-3F, 3 Allegro, 4 ShadowHand
geometry_msgs/PoseStamped pose        # pose of the hand's base link (URDF root after the virtual joints)
sensor_msgs/JointState posture        # the hand's own joints, URDF names, radians
sensor_msgs/JointState pregrasp_posture  # the same joints opened, for the approach
GraspQuality quality

# The approach, for an arm planner (what moveit_msgs/Grasp calls pre_grasp_approach), in the same frame:
geometry_msgs/PoseStamped pregrasp_pose   # the base link before the approach: ``pose`` moved back along
                                          # -approach_direction by approach_distance_m, same orientation
geometry_msgs/Vector3Stamped approach_direction  # unit vector the hand moves along from pregrasp_pose to pose
                                                 # (the way the palm faces); zero when not known
float64 approach_distance_m               # length of that straight approach, m
