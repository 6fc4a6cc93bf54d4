"""cerebra cerebellum: the 10 Hz safety loop between the sim and the brain."""
