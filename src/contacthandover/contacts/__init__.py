"""contacts stage."""
