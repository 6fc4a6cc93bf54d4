"""Small real HTTP servers over loopback that answer like the model servers people run."""
