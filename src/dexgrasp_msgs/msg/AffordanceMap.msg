# Per-point affordance scores for a free-text label, in the cloud's frame.

std_msgs/Header header
string label                    # the text that was asked for
sensor_msgs/PointCloud2 cloud   # fields x, y, z (float32) and score (float32, 0..1)
float32 threshold               # points with score >= threshold form the affordance region
string[] nearest_labels         # training labels closest to the text, best first
float32[] nearest_similarities  # their cosine similarity to the text
