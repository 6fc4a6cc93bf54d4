"""cerebra brain: one camera image + an instruction (+ a lidar summary) -> a velocity command."""
