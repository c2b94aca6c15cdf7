"""Robotiq 2F-85 / 2F-140 adaptive grippers over Modbus RTU: the register map, the driver, a simulated device."""
