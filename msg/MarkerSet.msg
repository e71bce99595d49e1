# The 15 virtual markers of the body model (HumanEva's joint set), or any named point set.
# Order when it carries the body's markers: thorax, pelvis, left_shoulder, left_elbow,
# left_wrist, right_shoulder, right_elbow, right_wrist, left_hip, left_knee, left_ankle,
# right_hip, right_knee, right_ankle, head (head = top of the head).
std_msgs/Header header          # frame_id: the world frame
string[] names                  # marker names, see below
geometry_msgs/Point[] positions # metres, in header.frame_id
# Per marker, how far the tracker's particles spread about it (the weighted RMS distance from
# their weighted mean, metres): small where the cameras pin the marker, larger where they do
# not (a limb no camera sees). Empty where unknown (ground truth, the best particle).
float64[] spread_m
