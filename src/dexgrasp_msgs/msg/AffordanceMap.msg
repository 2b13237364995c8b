# Per-point affordance scores for a free-text task, in the cloud's frame.
#
# The text is understood as a task (dexgrasp_affordance/tasks.toml): parts to hold and parts to keep free.
# Cloud fields: x, y, z, score, hold, free (float32). `score` is the paper's single-label score of the
# training label nearest to the text; `hold` and `free` pool the task's hold and free labels. Each is 1
# where it is the most likely reading of the point: task_threshold 0.99 keeps the points whose arg-max
# label is a hold (free) label; the selector's free margin makes the free parts conservative in space.

std_msgs/Header header
string label                    # the text that was asked for
sensor_msgs/PointCloud2 cloud   # fields x, y, z, score, hold, free (float32, 0..1)
float32 threshold               # points with score >= threshold form the paper's affordance region
float32 task_threshold          # points with hold (free) >= task_threshold form the hold (free) region
string[] nearest_labels         # training labels closest to the text, best first
float32[] nearest_similarities  # their cosine similarity to the text

string task                     # the task the text was understood as, e.g. "pour" ("label:grasp" for a bare label)
float32 task_similarity         # cosine similarity of the text to the task's closest phrasing (1: exact)
string task_phrasing            # that phrasing
string[] hold_labels            # labels whose parts the grasp should hold
string[] free_labels            # labels whose parts the grasp must leave free
string[] nearest_tasks          # the runners-up (tasks or label:...), best first
float32[] nearest_task_similarities
