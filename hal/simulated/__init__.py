"""The device logic the fake and the physics-simulated cells share.

Each backend supplies its world (how a motion moves things, what a frame shows); the state machines,
fault injection, error messages and config checks live here once, so both backends behave alike.
"""
