"""The NEXTAGE Open's own hand as a HAL Gripper, through the controller bridge.

The hand is driven by DIO valves (`robot._hands.gripper_l_open()` etc. on the robot PC): a
command opens or closes it fully and nothing reports back. So:

- `open()` / `close()` send the bridge's hand_open / hand_close and return at once;
- `is_moving()` is true until the configured `stroke_time_s` has passed since the last command;
- `width_m()` is the NOMINAL width of the last command (`open_width_m` / `closed_width_m`, the
  open width before any command), also during the stroke: the hand has no width feedback, and
  the closed width is not the object's width;
- `is_holding()`: the hand cannot tell, so the wrist's load decides, after the lift. The contract:
    * open, never closed, or still closing: False;
    * closed and the stroke over, but no lift reported yet (`after_lift()` not called since the
      close): True, PRESUMED -- an object resting in the bin puts no load on the wrist, so
      nothing can be judged before the lift; the grasp is accepted provisionally so that the
      lift takes place, and `holding_known` is False meanwhile;
    * after `after_lift()`: the wrist is read on every call (bias taken with the hand empty) and
      the answer is force magnitude >= `load_threshold_n`, so a harness that slips out later is
      seen too. `holding_known` is True.
  The cell calls `after_lift()` once the lift motion has ended (the arm still).
"""

from __future__ import annotations

from dataclasses import dataclass

from hal.errors import DeviceFault
from hal.interfaces import Clock, ForceTorqueSensor, Gripper
from hal.nextage.bridge_client import BridgeClient


@dataclass(frozen=True)
class NextageHandConfig:
    side: str = "left"  # "left" (on larm, the arm the cell picks with) or "right"
    stroke_time_s: float = 0.5  # the valves open or close the fingers fully within this time
    open_width_m: float = 0.06  # nominal finger gap when open (no feedback: set it to the hand's)
    closed_width_m: float = 0.0  # nominal gap when closed on nothing
    load_read_timeout_s: float = 0.1  # one wrist read when judging the load

    def __post_init__(self):
        if self.side not in ("left", "right"):
            raise ValueError(f"NextageHandConfig.side must be 'left' or 'right', got {self.side!r}")
        if not self.stroke_time_s > 0 or not self.load_read_timeout_s > 0:
            raise ValueError("NextageHandConfig.stroke_time_s and load_read_timeout_s must be > 0")
        if not self.open_width_m >= self.closed_width_m >= 0:
            raise ValueError("NextageHandConfig needs open_width_m >= closed_width_m >= 0")


class NextageHand(Gripper):
    name = "gripper"

    def __init__(
        self,
        bridge: BridgeClient,
        clock: Clock,
        wrist: ForceTorqueSensor,
        load_threshold_n: float,
        config: NextageHandConfig = NextageHandConfig(),
    ):
        if not load_threshold_n > 0:
            raise ValueError(f"load_threshold_n must be > 0 N, got {load_threshold_n!r}")
        self.bridge = bridge
        self.clock = clock
        self.wrist = wrist
        self.load_threshold_n = float(load_threshold_n)
        self.config = config
        self._closed = False
        self._commanded_s: float | None = None
        self._lifted = False
        self.last_load_n: float | None = None  # the last wrist load judged after a lift

    def connect(self) -> None:
        self.bridge.connect()  # moves nothing: the hand's state stays unknown until a command

    def open(self) -> None:
        self.bridge.hand_open(self.config.side)
        self._commanded(closed=False)

    def close(self) -> None:
        self.bridge.hand_close(self.config.side)
        self._commanded(closed=True)

    def is_moving(self) -> bool:
        return self._commanded_s is not None and self.clock.now() - self._commanded_s < self.config.stroke_time_s

    def width_m(self) -> float:
        return self.config.closed_width_m if self._closed else self.config.open_width_m

    @property
    def holding_known(self) -> bool:
        """Whether is_holding() is judged from the wrist (after a lift) rather than presumed."""
        return self._closed and self._lifted

    def after_lift(self) -> bool:
        """Report that the arm has lifted what the hand closed on; the load verdict from now on."""
        if not self._closed:
            raise DeviceFault(self.name, "after_lift() with the hand open: close it on something first")
        self._lifted = True
        return self.is_holding()

    def is_holding(self) -> bool:
        if not self._closed or self.is_moving():
            return False
        if not self._lifted:
            return True  # presumed until the lift: see the module docstring
        self.last_load_n = self.wrist.read(self.config.load_read_timeout_s).force_magnitude_n
        return self.last_load_n >= self.load_threshold_n

    def _commanded(self, closed: bool) -> None:
        self._closed, self._commanded_s, self._lifted, self.last_load_n = closed, self.clock.now(), False, None
