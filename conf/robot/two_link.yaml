# The paper's two-link pair (Section V-A): same joint limits, different link lengths.
name: two_link
source:
  lengths: [0.5, 0.5]
  joint_limits: [[-1.5707963267948966, 0.0], [0.4, 2.9]]
target:
  lengths: [0.7, 0.4]
  joint_limits: [[-1.5707963267948966, 0.0], [0.4, 2.9]]
