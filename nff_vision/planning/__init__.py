"""Planning: evaluation protocols and planners shared by the domains."""
