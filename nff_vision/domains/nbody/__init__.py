"""N-body (REBOUND): gravitational systems around a central mass."""
