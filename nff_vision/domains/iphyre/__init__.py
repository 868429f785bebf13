"""I-PHYRE: the public ``iphyre`` games on pymunk, an NFF over capsule contacts, springs and joints, and interactive planning."""
