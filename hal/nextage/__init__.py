"""NEXTAGE Open backend: kinematic model, IK, time parametrisation and motion planning for the left arm."""
