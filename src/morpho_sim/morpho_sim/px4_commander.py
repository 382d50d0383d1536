"""PX4 Commander's mode requirements, arming checks and failsafe selection, reduced to what the
strict simulated PX4 needs (pure: no I/O). Read from PX4-Autopilot (main, 2025/26; the
framework is v1.14's):

* ``commander/ModeUtil/mode_requirements.cpp`` -- what each navigation state needs
  (multicopter): :data:`REQUIREMENTS`, :data:`PREVENT_ARMING`. AUTO.LOITER and AUTO.RTL need a
  *global* position on a multicopter; AUTO.LAND a (relaxed) local position and altitude;
  DESCEND only an attitude; OFFBOARD an attitude and the offboard signal (with attitude or
  rate setpoints no position: ``offboardCheck.cpp`` adds position only for position/velocity
  offboard).
* ``commander/failsafe/framework.cpp`` ``modeCanRun`` / ``getSelectedAction`` -- the
  fall-through chain Hold -> RTL -> Land -> Descend -> Terminate (``COM_POS_FS_ACT`` 1 skips
  Descend), and "already landing: RTL becomes a warning".
* ``commander/failsafe/failsafe.cpp`` ``checkModeFallback`` as v1.14/v1.15 have it (the version
  with ``COM_POSCTL_NAVL`` and ``_manual_control_lost_at_arming``) -- offboard loss maps
  ``COM_OBL_RC_ACT`` to an action and a new intended mode (0 Position, the default); Position
  that cannot run (no local position) falls back to Altitude, Altitude to Stabilized
  (``COM_POSCTL_NAVL`` 0; 1: to Land, then Descend); an intended mode that cannot run becomes
  RTL. ``modeCanRun`` ignores manual control ("handled separately"), and with no RC since
  arming the manual-control-loss failsafe is ignored, so **v1.15 without RC falls back to
  Altitude (or Position) mode with centred sticks**, not to a landing: altitude held on the
  barometer, attitude level, no horizontal control. PX4 main (after v1.16) replaces a stick
  fallback without manual control by ``NAV_RCL_ACT``'s action
  (``manualControlLossFallbackAction``, failsafe.h): ``rcl_replaces_stick_fallback``.
  The mode fallback is registered with ``UserTakeoverAllowed::Always``, so
  ``checkFailsafe`` starts no ``COM_FAIL_ACT_T`` delay for it (only ``Auto`` actions, e.g.
  RC or datalink loss, get the delayed Hold), and ``clearDelayIfNeeded`` drops any delay when
  Hold cannot run (no local/global position).
* ``framework.cpp`` ``notifyUser`` -- STATUSTEXT "Failsafe activated" (critical), or
  "Failsafe activated: entering Hold for N seconds" for a delayed action.
* ``HealthAndArmingChecks/checks/estimatorCheck.cpp`` ``checkPosVelValidity`` -- position
  validity with hysteresis: invalid at once, valid again after 1 s of passing; the accuracy
  limit ``COM_POS_FS_EPH`` (x 2.5 while valid); stale after 1 s.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

__all__ = ["Action", "Flags", "REQUIREMENTS", "PREVENT_ARMING", "mode_can_run", "check_mode_fallback",
           "select_action", "mode_from_action", "PosVelValidity", "Failsafe"]

OFFBOARD, LOITER, LAND, DESCEND, RTL = "OFFBOARD", "AUTO.LOITER", "AUTO.LAND", "DESCEND", "AUTO.RTL"
POSCTL, ALTCTL, STAB, TERMINATION = "POSCTL", "ALTCTL", "STABILIZED", "TERMINATION"

#: mode_requirements.cpp, multicopter (manual control is handled separately, as modeCanRun does)
REQUIREMENTS = {
    OFFBOARD: {"attitude", "offboard_signal"},
    LOITER: {"attitude", "local_position", "global_position", "local_alt"},
    LAND: {"attitude", "local_alt", "local_position_relaxed"},
    DESCEND: {"attitude"},
    RTL: {"attitude", "local_position", "global_position", "local_alt", "home_position"},
    POSCTL: {"attitude", "local_alt", "local_position_relaxed"},
    ALTCTL: {"attitude", "local_alt"},
    STAB: {"attitude"},
    TERMINATION: set(),
}
PREVENT_ARMING = {LAND, DESCEND, RTL, TERMINATION}


class Action(enum.IntEnum):
    """FailsafeBase::Action (later ones take precedence)."""
    NONE = 0
    WARN = 1
    FALLBACK_POSCTL = 2
    FALLBACK_ALTCTL = 3
    FALLBACK_STAB = 4
    HOLD = 5
    RTL = 6
    LAND = 7
    DESCEND = 8
    DISARM = 9
    TERMINATE = 10


ACTION_NAMES = {Action.HOLD: "Hold", Action.RTL: "Return", Action.LAND: "Land", Action.DESCEND: "Descend",
                Action.TERMINATE: "Terminate", Action.DISARM: "Disarm", Action.FALLBACK_POSCTL: "Position",
                Action.FALLBACK_ALTCTL: "Altitude", Action.FALLBACK_STAB: "Stabilized"}


@dataclass
class Flags:
    """failsafe_flags_s, the conditions modelled (True = failing)."""
    attitude_invalid: bool = False
    local_position_invalid: bool = True
    global_position_invalid: bool = True
    local_altitude_invalid: bool = True
    offboard_control_signal_lost: bool = True
    home_position_invalid: bool = True
    manual_control_signal_lost: bool = True     # SITL here has no RC

    def failing(self) -> set:
        out = set()
        if self.attitude_invalid:
            out.add("attitude")
        if self.local_position_invalid:
            out |= {"local_position", "local_position_relaxed"}
        if self.global_position_invalid:
            out.add("global_position")
        if self.local_altitude_invalid:
            out.add("local_alt")
        if self.offboard_control_signal_lost:
            out.add("offboard_signal")
        if self.home_position_invalid:
            out.add("home_position")
        return out


def mode_can_run(flags: Flags, mode: str) -> bool:
    return not (REQUIREMENTS[mode] & flags.failing())


def _offboard_loss(com_obl_rc_act: int):
    """failsafe.cpp fromOffboardLossActParam: (action, new user intended mode)."""
    return {1: (Action.FALLBACK_ALTCTL, ALTCTL), 2: (Action.FALLBACK_STAB, STAB), 3: (Action.RTL, RTL),
            4: (Action.LAND, LAND), 5: (Action.HOLD, LOITER), 6: (Action.TERMINATE, TERMINATION),
            7: (Action.DISARM, None)}.get(int(com_obl_rc_act), (Action.FALLBACK_POSCTL, POSCTL))


def _rcl_action(nav_rcl_act: int) -> Action:
    """failsafe.cpp fromNavDllOrRclActParam (0 disabled and 7 hold-without-failsafe: None)."""
    return {1: Action.HOLD, 2: Action.RTL, 3: Action.LAND, 5: Action.TERMINATE,
            6: Action.DISARM}.get(int(nav_rcl_act), Action.NONE)


def check_mode_fallback(flags: Flags, intended: str, com_obl_rc_act: int, nav_rcl_act: int,
                        com_posctl_navl: int = 0, rcl_replaces_stick_fallback: bool = False) -> Action:
    """failsafe.cpp Failsafe::checkModeFallback (v1.14/v1.15; see the module docstring)."""
    action = Action.NONE
    if flags.offboard_control_signal_lost and "offboard_signal" in REQUIREMENTS[intended]:
        action, new_mode = _offboard_loss(com_obl_rc_act)
        if action == Action.DISARM:
            return action
        intended = new_mode
    if int(com_posctl_navl) == 1:                 # Land_Descend
        if intended == POSCTL and not mode_can_run(flags, intended):
            action, intended = Action.LAND, LAND
            if not mode_can_run(flags, intended):
                action, intended = Action.DESCEND, DESCEND
    else:                                         # Altitude_Manual (default)
        if intended == POSCTL and not mode_can_run(flags, intended):
            action, intended = Action.FALLBACK_ALTCTL, ALTCTL
        if intended == ALTCTL and not mode_can_run(flags, intended):
            action, intended = Action.FALLBACK_STAB, STAB
    if rcl_replaces_stick_fallback and flags.manual_control_signal_lost and action in (
            Action.FALLBACK_POSCTL, Action.FALLBACK_ALTCTL, Action.FALLBACK_STAB):
        action = _rcl_action(nav_rcl_act)        # PX4 main only (manualControlLossFallbackAction)
    if not mode_can_run(flags, intended):
        action = Action.RTL
    return action


def select_action(flags: Flags, action: Action, intended: str, com_pos_fs_act: int = 0) -> Action:
    """framework.cpp getSelectedAction: the fall-through to what can run, and the AUTO.LAND exception."""
    chain = [(Action.FALLBACK_POSCTL, POSCTL), (Action.FALLBACK_ALTCTL, ALTCTL), (Action.FALLBACK_STAB, STAB),
             (Action.HOLD, LOITER), (Action.RTL, RTL), (Action.LAND, LAND), (Action.DESCEND, DESCEND)]
    if action in (Action.NONE, Action.WARN, Action.DISARM, Action.TERMINATE):
        selected = action
    else:
        selected = Action.TERMINATE
        for a, mode in chain:
            if a < action:
                continue
            if mode_can_run(flags, mode) and not (a == Action.DESCEND and com_pos_fs_act == 1):
                selected = a
                break
    if intended == LAND and selected == Action.RTL and mode_can_run(flags, LAND):
        selected = Action.WARN
    return selected


def mode_from_action(action: Action, intended: str) -> str:
    return {Action.FALLBACK_POSCTL: POSCTL, Action.FALLBACK_ALTCTL: ALTCTL, Action.FALLBACK_STAB: STAB,
            Action.HOLD: LOITER, Action.RTL: RTL, Action.LAND: LAND, Action.DESCEND: DESCEND,
            Action.TERMINATE: TERMINATION}.get(action, intended)


@dataclass
class PosVelValidity:
    """estimatorCheck.cpp checkPosVelValidity (hysteresis in level and time)."""
    valid: bool = False
    last_fail_s: float = 0.0

    def update(self, t: float, data_valid: bool, accuracy: float, required: float) -> bool:
        req = required * 2.5 if self.valid else required
        passing = data_valid and accuracy < req
        if passing:
            if not self.valid and t > self.last_fail_s + 1.0:
                self.valid = True
        else:
            self.valid = False
            self.last_fail_s = t
        return self.valid


@dataclass
class Failsafe:
    """The selected action over time (framework.cpp FailsafeBase::update, the mode-fallback path)."""
    selected: Action = Action.NONE
    notes: list = field(default_factory=list)

    def update(self, armed: bool, intended: str, flags: Flags, com_obl_rc_act: int, nav_rcl_act: int,
               com_pos_fs_act: int = 0, com_posctl_navl: int = 0):
        """(mode to fly, selected action, STATUSTEXT to send or None)."""
        if not armed:
            self.selected = Action.NONE
            return intended, Action.NONE, None
        action = check_mode_fallback(flags, intended, com_obl_rc_act, nav_rcl_act, com_posctl_navl)
        action = select_action(flags, action, intended, com_pos_fs_act)
        text = None
        if action > self.selected and action != Action.WARN:
            text = "Failsafe activated"          # notifyUser, no delay (see the module docstring)
            self.notes.append(f"Failsafe activated: switching to {ACTION_NAMES.get(action, action.name)}")
        self.selected = action
        return mode_from_action(action, intended), action, text


def finite(x) -> bool:
    return x is not None and math.isfinite(x)
