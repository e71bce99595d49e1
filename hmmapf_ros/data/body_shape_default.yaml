# Default body shape of the 31-DOF, 10-cone model (hmmapf_ros.body.BodyShape). SI units: metres.
#
# Keys: `lengths_m` holds the 18 lengths L0..L17 of HumanEva's ComputeLimbLengths order by name
# (the foot and hand slots are unused and may be omitted); `cones` holds, per cone, the radius
# at the cone frame's origin (proximal), at the far end (distal), and the x/y scales of the
# elliptical cross-section (local x, y of the cone frame).
#
# Lengths: the mean over the three CMU walking subjects 07, 35 and 39 of the per-subject means
# of the CMU joint distances (cmu-mocap.md Sec. 3.2), measured by the mocap importer
# (hmmapf_ros.mocap) on /work/shared/data/cmu-walk; left and right are kept separate.
#
# Radii and scales: the rules of HumanEva's ComputeLimbParameters (body-model.md Sec. 1.4)
# applied to typical adult widths, which are estimates, not measurements of these subjects:
#   knee width 0.10 m, ankle width 0.07 m, elbow width 0.075 m, wrist width 0.055 m,
#   chest half-width 0.155 m at the thorax, waist/pelvis half-width 0.135 m,
#   chest depth / width about 0.65 (the x-scale from the sternum-T10 depth),
#   thigh proximal radius 0.08 m (half the thigh width below the groin),
#   upper-arm proximal radius 0.05 m (the shoulder offset), neck radius 0.06 m,
#   head radius 0.085 m with a front-back / side ratio of 1.15.
# The torso radius is the half-width of the trunk itself (HumanEva's shoulder-marker width
# minus 7 mm would put hanging forearms inside the torso); the calves, forearms and limbs are
# circular (scale 1), as in ComputeLimbParameters.
format: hmmapf_ros/body_shape
version: 1
lengths_m:
  torso: 0.4577             # L0  pelvis (hip-joint midpoint) -> thorax (neck base)
  left_hip_offset: 0.0913   # L1  pelvis -> left hip joint centre
  left_thigh: 0.3987        # L2  hip -> knee
  left_shin: 0.4263         # L3  knee -> ankle
  left_foot: 0.0            # L4  unused
  right_hip_offset: 0.0913  # L5
  right_thigh: 0.3987       # L6
  right_shin: 0.4263        # L7
  right_foot: 0.0           # L8  unused
  left_clavicle: 0.1923     # L9  thorax -> left shoulder joint centre
  left_upper_arm: 0.2757    # L10 shoulder -> elbow
  left_forearm: 0.1897      # L11 elbow -> wrist
  left_hand: 0.0            # L12 unused
  right_clavicle: 0.1923    # L13
  right_upper_arm: 0.2757   # L14
  right_forearm: 0.1897     # L15
  right_hand: 0.0           # L16 unused
  head: 0.2773              # L17 neck base -> top of head (HumanEva hard-codes 0.316103)
cones:
  torso: {radius_proximal_m: 0.135, radius_distal_m: 0.155, scale_x: 0.65, scale_y: 1.0}
  left_thigh: {radius_proximal_m: 0.08, radius_distal_m: 0.05, scale_x: 1.0, scale_y: 1.0}
  left_calf: {radius_proximal_m: 0.05, radius_distal_m: 0.035, scale_x: 1.0, scale_y: 1.0}
  right_thigh: {radius_proximal_m: 0.08, radius_distal_m: 0.05, scale_x: 1.0, scale_y: 1.0}
  right_calf: {radius_proximal_m: 0.05, radius_distal_m: 0.035, scale_x: 1.0, scale_y: 1.0}
  left_upper_arm: {radius_proximal_m: 0.05, radius_distal_m: 0.0375, scale_x: 1.0, scale_y: 1.0}
  left_forearm: {radius_proximal_m: 0.0375, radius_distal_m: 0.0275, scale_x: 1.0, scale_y: 1.0}
  right_upper_arm: {radius_proximal_m: 0.05, radius_distal_m: 0.0375, scale_x: 1.0, scale_y: 1.0}
  right_forearm: {radius_proximal_m: 0.0375, radius_distal_m: 0.0275, scale_x: 1.0, scale_y: 1.0}
  head: {radius_proximal_m: 0.06, radius_distal_m: 0.085, scale_x: 1.15, scale_y: 1.0}
