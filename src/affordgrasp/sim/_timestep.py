"""The physics step the cell, the robot and the objects' contacts are tuned for."""

# s: three steps to the 10 ms control tick. The objects' contact time constant is two of these
# steps (the stiffest MuJoCo allows), the hand's 8 ms constant more than two.
TIMESTEP = 1 / 300
