# The tracker's full estimate for one synchronised camera set (see docs/interfaces.md).
# header.stamp equals the input set's stamp; header.frame_id is the world frame.
std_msgs/Header header

# Track status
uint8 STATUS_WAITING_FOR_BACKGROUND = 0  # learning the background model
uint8 STATUS_NO_PERSON = 1               # no person seen in the foreground
uint8 STATUS_INITIALISING = 2            # searching for the person's pose
uint8 STATUS_TRACKING = 3                # the filter follows the person
uint8 STATUS_LOST = 4                    # track lost; re-initialising on the next sets
uint8 status
uint32 reinitialisations                 # automatic re-initialisations since start

# Filter settings in force
string filter                            # "hmm_apf" or "apf"
uint32 n_particles                       # particles per annealing layer (B)
uint32 n_layers                          # annealing layers (R)
uint32 n_cameras                         # cameras whose evidence entered this step

# Pose: the 31 degrees of freedom (radians, pelvis translation in metres)
string[] joint_names
float64[] joint_positions                # weighted mean over the final particle set
float64[] best_joint_positions           # the highest-weight particle
MarkerSet markers                        # markers of the weighted-mean pose
MarkerSet best_markers                   # markers of the best particle

# Particle-set statistics of the final layer
float64 effective_sample_size            # 1 / sum(w_i^2) of the normalised weights
float64 best_log_weight                  # log w of the best particle (Eq. 8, Eq. 9)
float64 mean_log_weight                  # weighted mean of log w
float64[] annealing_betas                # beta per layer, first (r = R) to last (r = 1)
int32 hmm_state                          # most likely HMM state of the mean pose, -1 for apf

# Timing of this step, seconds per stage (e.g. evidence, propagation, weighting, resampling)
string[] timing_names
float64[] timing_s
