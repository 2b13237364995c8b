# How a grasp fared in the discriminators. Fields stay at their defaults until a stage fills them.

# Physics Discriminator (dexgrasp_physics)
bool physics_checked false
bool physics_valid false
string physics_protocol            # "paper" (0.5 m/s^2) or "strict" (9.81 m/s^2)
string[] test_directions           # e.g. ["+x", "-x", "+y", "-y", "+z", "-z"]
float64[] displacement_m           # object displacement per test direction, metres, same order
float64 max_penetration_m 0.0      # deepest point of the hand inside the object, metres
string failure_reason              # empty when valid

# Functional Discriminator (dexgrasp_selector)
bool affordance_checked false
float64 affordance_distance_m 0.0  # Chamfer distance, contact region to the hold (task) or affordance (paper) region, m
uint32 contact_points 0            # object points in the contact region
uint32 hold_contact_points 0       # of those, on the task's hold region (selection_mode task)
uint32 free_points_touched 0       # free-region points within the free margin of the hand (0: keeps them free)

# Overall rank score: higher is better
float64 score 0.0
