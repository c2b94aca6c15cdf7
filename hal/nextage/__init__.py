"""NEXTAGE Open backend: arm model, IK, trajectories, the controller bridge and the wrist F/T sensor."""
