"""Step I: into the robot frame, crop to the box, remove outliers, segment."""
