"""Code shared by several cerebra services (never service logic)."""
