"""What the ground station must know of one autopilot: its modes, how it is armed, taken off and
put to follow setpoints, which type masks it accepts, how it encodes parameters and says it
cannot arm. One subclass per autopilot (:mod:`.ardupilot`, :mod:`.px4`); the rest of gcs-tau asks
these objects and never compares autopilot names."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar, Literal

from gcs_tau.mavlink.dialect import mavlink

if TYPE_CHECKING:
    from gcs_tau.mavlink.state import VehicleState

Autopilot = Literal["ardupilot", "px4"]

INT_PARAM_TYPES = (mavlink.MAV_PARAM_TYPE_UINT8, mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_UINT16,
                   mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_UINT32, mavlink.MAV_PARAM_TYPE_INT32)


class AutopilotType:
    """One autopilot's rules, as the ground station needs them (class attributes are plain data).

    ``offboard_mode`` follows external setpoints; ``arming_mode`` is set before arming (None: arm
    in any mode); ``stream_before_offboard`` vehicle s of setpoints before ``offboard_mode`` is
    commanded (None: it is entered before arming); ``hold_mode``/``land_mode``/``rtl_mode`` the
    modes of the abort and end actions; ``refusal_prefixes`` the STATUSTEXT starts saying why it
    cannot arm."""

    name: ClassVar[Autopilot]
    label: ClassVar[str]
    """How messages name it."""
    mav_autopilot: ClassVar[int]
    modes: ClassVar[dict[str, int]]
    offboard_mode: ClassVar[str]
    arming_mode: ClassVar[str | None] = None
    stream_before_offboard: ClassVar[float | None] = None
    arming_fallback: ClassVar[str | None] = None
    """The mode a disarmed vehicle that :meth:`cannot_arm_in` its mode is put in."""
    hold_mode: ClassVar[str]
    land_mode: ClassVar[str] = "LAND"
    rtl_mode: ClassVar[str] = "RTL"
    refusal_prefixes: ClassVar[tuple[str, ...]]
    hold_profile: ClassVar[str | None] = None
    """The ``gcs-tau tune`` profile that steadies a vehicle that cannot hold its start (None: none helps)."""
    quiet_streams: ClassVar[dict[str, float]] = {}
    """Streams it sends unasked on the ground station's link that the flight does not read, set for
    the flight with MAV_CMD_SET_MESSAGE_INTERVAL (Hz, vehicle time; 0: off, interval -1)."""
    restores_defaults: ClassVar[bool] = False
    """At the end, every stream the flight set (requested and quieted) is put back to the autopilot's
    default rate (SET_MESSAGE_INTERVAL interval 0)."""
    unrequested_hz: ClassVar[dict[str, float]] = {}
    """What it still sends unasked during the flight (Hz, vehicle time), for the link budget."""
    extrapolates_setpoints: ClassVar[bool] = False
    """Between two position setpoints it moves the target on with their velocity and acceleration
    (ArduCopter GUIDED); False: it holds the position setpoint, the velocity fed forward (PX4 OFFBOARD),
    and lags the plan by the held setpoint's mean lag.
    :mod:`gcs_tau.flight.rate` models its error between setpoints from this."""
    min_setpoint_hz: ClassVar[float] = 4.0
    """Hz: the lowest setpoint rate it keeps following at (one lost setpoint included)."""
    auto_disarm_param: ClassVar[str]
    """The parameter after which an armed vehicle still on the ground disarms itself."""
    auto_disarm_default: ClassVar[float] = 10.0
    """s: that parameter's default."""
    setpoint_timeout_param: ClassVar[str]
    """The parameter (s) after which it stops following a setpoint stream that fell silent
    (:mod:`gcs_tau.flight.phases.timeout` bounds it for a flight)."""

    def auto_disarm(self) -> str:
        """How messages name its auto disarm: ``DISARM_DELAY, 10 s by default``."""
        return f"{self.label} {self.auto_disarm_param}, {self.auto_disarm_default:g} s by default"

    def __repr__(self) -> str:
        return f"<autopilot {self.name}>"

    # ------------------------------------------------------------------ modes

    def mode_number(self, name: str) -> int:
        """custom_mode of a mode name; ``KeyError`` naming the known modes if unknown."""
        try:
            return self.modes[name.upper()]
        except KeyError:
            raise KeyError(f"{self.name} has no mode {name!r}; known: {', '.join(sorted(self.modes))}") from None

    def mode_name(self, custom_mode: int) -> str:
        """Mode name of a HEARTBEAT custom_mode (``UNKNOWN(n)`` if not in the table)."""
        raise NotImplementedError

    def set_mode_params(self, custom_mode: int) -> tuple[float, ...]:
        """MAV_CMD_DO_SET_MODE param2.. for ``custom_mode`` (param1 is MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)."""
        raise NotImplementedError

    def action_mode(self, action: str) -> str:
        """The mode of an abort/end action (``hold``, ``land``, ``rtl``)."""
        return {"hold": self.hold_mode, "land": self.land_mode, "rtl": self.rtl_mode}[action]

    def cannot_arm_in(self, state: VehicleState) -> bool:
        """A disarmed vehicle (heartbeat known) sitting in a mode it refuses to arm in, which the
        ground station leaves for ``arming_mode`` before the checks (False: arm where it is)."""
        return False

    # ------------------------------------------------------------------ takeoff, setpoints, parameters

    def takeoff_params(self, altitude_amsl: float, home_alt: float | None) -> tuple[float, ...]:
        """MAV_CMD_NAV_TAKEOFF param1..7 to ``altitude_amsl`` (m AMSL); ``home_alt`` (m AMSL) the home
        the vehicle uses now (``ValueError`` when it is needed and unknown)."""
        raise NotImplementedError

    def setpoint_fields(self, frame: Literal["local", "global"], position: bool, velocity: bool,
                        acceleration: bool) -> tuple[bool, bool, bool]:
        """The (position, velocity, acceleration) of a SET_POSITION_TARGET_* it follows as asked;
        ``ValueError`` for a combination it does not follow."""
        if not (position or velocity or acceleration):
            raise ValueError("a setpoint needs at least one of position, velocity, acceleration")
        return position, velocity, acceleration

    def encode_param(self, value: float, param_type: int) -> float:
        """The ``param_value`` float carrying ``value`` of ``param_type``."""
        return float(value)

    def decode_param(self, raw: float, param_type: int) -> float:
        """The value carried as ``raw`` in a PARAM_VALUE of ``param_type``."""
        return float(raw)

    # ------------------------------------------------------------------ health

    def prearm_reported(self, state: VehicleState) -> bool:
        """Whether its SYS_STATUS health bit ``PREARM_CHECK`` tells if its pre-arm checks pass."""
        return bool(state.sensors_present & mavlink.MAV_SYS_STATUS_PREARM_CHECK)

    def in_termination(self, state: VehicleState) -> bool:
        """True when it says it is in flight termination (HEARTBEAT ``MAV_STATE_FLIGHT_TERMINATION``)."""
        return state.system_status == mavlink.MAV_STATE_FLIGHT_TERMINATION


