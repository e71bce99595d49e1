"""Motion-capture import: Acclaim ASF/AMC reading, fitting to the 31-DOF model, the dataset.

The paper converts all MoCap frames of the activity "into a set of joint angle vectors
describing the corresponding configurations of a 31-DOF body model" (Sec. 4, before Eq. 1).
:mod:`hmmapf_ros.mocap.acclaim` reads CMU's ASF/AMC files, :mod:`hmmapf_ros.mocap.fit` fits the
body model to their joints, and :mod:`hmmapf_ros.mocap.dataset` stores and loads the result.
"""
