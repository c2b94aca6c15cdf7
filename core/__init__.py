"""Shared types that every layer uses: depth frames and the camera model, the action table, poses.

This package imports no other package of the project, so `hal/` and `policy/` can both build on it.
"""
