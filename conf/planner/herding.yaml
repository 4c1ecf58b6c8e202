# The herding baseline for a group of followers (needs leader=lead): Strömbom et al.'s
# collect/drive switch (2014) for a leader who attracts, r_a = world.separation
# (src/stackguide/control/herding.py). It steers with the no-model law (its policy.gap and
# offset, from no_model.yaml): collect leads the straggler back to the group's centroid, drive
# leads the group down the geodesic field policy.gap + r_a sqrt(k) ahead of its centroid. No
# follower model; model.path is not used.
defaults:
  - no_model
  - _self_

name: herding
kind: herding
