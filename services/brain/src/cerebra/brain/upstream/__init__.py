"""What the HTTP model backends share about their upstream: liveness, structured-output modes, image checks."""
