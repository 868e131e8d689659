"""Design: the global design QP over linearly entering parameters, and design cases."""
