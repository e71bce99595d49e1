# Default body shape of the 31-DOF, 10-cone model (hmmapf_ros.body.BodyShape). SI units: metres.
#
# Keys: `lengths_m` holds the 18 lengths L0..L17 of HumanEva's ComputeLimbLengths order by name
# (the foot and hand slots are unused and may be omitted); `cones` holds, per cone, the radius
# at the cone frame's origin (proximal), at the far end (distal), and the x/y scales of the
# elliptical cross-section (local x, y of the cone frame).
#
# Lengths: the mean over the three CMU walking subjects 07, 35 and 39 of the per-subject means
# of the CMU joint distances (cmu-mocap.md Sec. 3.2), measured by the mocap importer
# (hmmapf_ros.cli.import_mocap) on /work/shared/data/cmu-walk at 60 Hz; left and right are kept
# separate. Per subject (mm):
#   subject  L0     L1    L2     L3     L6     L7     L9     L10    L11    L13    L14    L15    L17
#   07       480.0  99.9  390.9  418.0  403.9  402.4  191.2  280.4  189.5  193.0  294.6  189.9  250.1
#   35       448.6  94.9  418.3  447.4  429.7  451.1  199.3  285.9  203.3  206.8  302.8  202.1  290.4
#   39       444.6  79.3  387.4  413.7  392.6  413.4  186.5  261.2  175.6  184.7  257.3  182.2  292.3
#
# Radii and scales: the rules of HumanEva's ComputeLimbParameters (body-model.md Sec. 1.4)
# applied to typical adult widths, which are estimates, not measurements of these subjects:
#   knee width 0.10 m, ankle width 0.07 m, elbow width 0.075 m, wrist width 0.055 m,
#   thigh proximal radius 0.08 m (half the thigh width below the groin),
#   upper-arm proximal radius 0.05 m (the shoulder offset), neck radius 0.06 m,
#   head radius 0.085 m with a front-back / side ratio of 1.15.
# The torso is the trunk without the arms: half-width 0.11 m at the pelvis end and 0.125 m at
# the thorax end, depth/width 0.85. HumanEva's rule (shoulder-marker half-width minus 7 mm,
# about 0.19 m) puts hanging forearms inside the torso. These radii are chosen so that no
# 60 Hz frame of the three subjects' walking (shipped cmu_walk.npz, each subject's lengths) is
# self-intersecting; 0.135/0.155 m with depth/width 0.65 flagged 46 % of subject 39's frames,
# whose arms swing close to the trunk. The limbs are circular (scale 1), as in
# ComputeLimbParameters.
format: hmmapf_ros/body_shape
version: 1
lengths_m:
  torso: 0.4577             # L0  pelvis (hip-joint midpoint) -> thorax (neck base)
  left_hip_offset: 0.0914   # L1  pelvis -> left hip joint centre
  left_thigh: 0.3988        # L2  hip -> knee
  left_shin: 0.4263         # L3  knee -> ankle
  left_foot: 0.0            # L4  unused
  right_hip_offset: 0.0914  # L5
  right_thigh: 0.4087       # L6
  right_shin: 0.4223        # L7
  right_foot: 0.0           # L8  unused
  left_clavicle: 0.1923     # L9  thorax -> left shoulder joint centre
  left_upper_arm: 0.2758    # L10 shoulder -> elbow
  left_forearm: 0.1895      # L11 elbow -> wrist
  left_hand: 0.0            # L12 unused
  right_clavicle: 0.1948    # L13
  right_upper_arm: 0.2849   # L14
  right_forearm: 0.1914     # L15
  right_hand: 0.0           # L16 unused
  head: 0.2776              # L17 neck base -> top of head (HumanEva hard-codes 0.316103)
cones:
  torso: {radius_proximal_m: 0.11, radius_distal_m: 0.125, scale_x: 0.85, scale_y: 1.0}
  left_thigh: {radius_proximal_m: 0.08, radius_distal_m: 0.05, scale_x: 1.0, scale_y: 1.0}
  left_calf: {radius_proximal_m: 0.05, radius_distal_m: 0.035, scale_x: 1.0, scale_y: 1.0}
  right_thigh: {radius_proximal_m: 0.08, radius_distal_m: 0.05, scale_x: 1.0, scale_y: 1.0}
  right_calf: {radius_proximal_m: 0.05, radius_distal_m: 0.035, scale_x: 1.0, scale_y: 1.0}
  left_upper_arm: {radius_proximal_m: 0.05, radius_distal_m: 0.0375, scale_x: 1.0, scale_y: 1.0}
  left_forearm: {radius_proximal_m: 0.0375, radius_distal_m: 0.0275, scale_x: 1.0, scale_y: 1.0}
  right_upper_arm: {radius_proximal_m: 0.05, radius_distal_m: 0.0375, scale_x: 1.0, scale_y: 1.0}
  right_forearm: {radius_proximal_m: 0.0375, radius_distal_m: 0.0275, scale_x: 1.0, scale_y: 1.0}
  head: {radius_proximal_m: 0.06, radius_distal_m: 0.085, scale_x: 1.15, scale_y: 1.0}
