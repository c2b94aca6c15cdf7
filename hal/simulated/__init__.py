"""The device logic the fake and the physics-simulated cells share.

Each backend supplies its world (how a motion moves things, what a frame shows); the state machines,
fault injection, error messages and config checks live here once, so both backends behave alike.

Modules: arm (motion state machine, injected motion faults), camera (capture timing, camera faults,
sensor effects), gripper (finger travel), wrist (F/T sampling, noise, bias, silence), faults (the
injector), referee, attempt (the grasp record each backend's attempt record extends), backend,
config_fields (the config fields both configs declare once), config_checks (their checks).
"""
