"""Autopilot adapters: detection, modes, commands, entry sequence, parameter verdicts."""

from __future__ import annotations

import pytest

from offboard.core.autopilots import (
    ArduPilotAutopilot,
    AutopilotAdapter,
    GenericAutopilot,
    ParamReadings,
    Px4Autopilot,
    VehicleStatus,
    adapter_for,
)
from offboard.core.session.autopilot import GenericAutopilot as SessionGeneric
from offboard.mavlink.ardupilot_modes import CopterMode
from offboard.mavlink.generic_autopilot import GenericMode
from offboard.mavlink.messages.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_STATE_ACTIVE,
    MAV_STATE_CRITICAL,
    MAV_STATE_EMERGENCY,
)
from offboard.mavlink.px4_modes import LAND_MODE, LOITER_MODE, OFFBOARD_MODE, POSCTL_MODE

SLUGS, GENERIC, ARDUPILOT, PX4 = 2, 0, 3, 12


def test_detection_from_the_heartbeat_autopilot() -> None:
    assert isinstance(adapter_for(GENERIC), GenericAutopilot)
    assert isinstance(adapter_for(PX4), Px4Autopilot)
    assert isinstance(adapter_for(ARDUPILOT), ArduPilotAutopilot)
    assert adapter_for(SLUGS) is None
    assert adapter_for(8) is None  # MAV_AUTOPILOT_INVALID: a companion, not a vehicle
    assert isinstance(adapter_for(SLUGS, generic_autopilots=(0, 2)), GenericAutopilot)
    assert SessionGeneric is GenericAutopilot  # the session's old name is the adapter


def test_every_adapter_satisfies_the_protocol() -> None:
    adapters: list[AutopilotAdapter] = [GenericAutopilot(), Px4Autopilot(), ArduPilotAutopilot()]
    assert [a.name for a in adapters] == ["generic", "PX4", "ArduPilot"]
    assert [a.output_modes for a in adapters] == [
        ("actuator", "motor_speed"),
        ("attitude_rate",),
        ("attitude_rate",),
    ]
    assert [a.param_encoding for a in adapters] == ["cast", "bytewise", "cast"]
    assert [[p.name for p in a.parameters] for a in adapters] == [
        [],
        ["MPC_THR_HOVER", "COM_OF_LOSS_T"],
        ["MOT_THST_HOVER", "GUID_OPTIONS", "ATC_ANGLE_BOOST", "GUID_TIMEOUT"],
    ]


def test_the_entry_sequences() -> None:
    generic, px4, ardu = GenericAutopilot(), Px4Autopilot(), ArduPilotAutopilot()
    assert generic.arm_mode() is None
    assert generic.entry_stream_s == 0.0
    mode = px4.arm_mode()
    assert (mode.command, mode.params[:3], mode.purpose) == (
        MAV_CMD_DO_SET_MODE,
        (1.0, 6.0, 0.0),
        "arm_mode",
    )
    assert px4.entry_stream_s >= 1.2
    mode = ardu.arm_mode()
    assert (mode.command, mode.params[:2]) == (MAV_CMD_DO_SET_MODE, (1.0, 20.0))
    assert ardu.entry_stream_s == 0.0
    for a in (generic, px4, ardu):
        arm = a.arm(True)
        assert (arm.command, arm.params[:2], arm.purpose) == (
            MAV_CMD_COMPONENT_ARM_DISARM,
            (1.0, 0.0),
            "arm",
        )
        assert a.arm(False, force=True).params[:2] == (0.0, 21196.0)


def test_the_stop_and_take_over_commands() -> None:
    generic, px4, ardu = GenericAutopilot(), Px4Autopilot(), ArduPilotAutopilot()
    assert generic.land().command == MAV_CMD_NAV_LAND
    assert generic.hold().command == MAV_CMD_NAV_LOITER_UNLIM
    assert generic.offboard().params[:2] == (1.0, 1.0)
    assert px4.land().params[:3] == (1.0, 4.0, 6.0)  # AUTO.LAND
    assert px4.hold().params[:3] == (1.0, 4.0, 3.0)  # AUTO.LOITER
    assert px4.offboard().params[:3] == (1.0, 6.0, 0.0)
    assert ardu.land().params[:2] == (1.0, 9.0)
    assert ardu.hold().params[:2] == (1.0, 5.0)
    assert ardu.offboard().params[:2] == (1.0, 20.0)
    for a in (px4, ardu):
        assert {a.land().command, a.hold().command, a.offboard().command} == {MAV_CMD_DO_SET_MODE}
        assert (a.land().purpose, a.hold().purpose, a.offboard().purpose) == (
            "land",
            "hold",
            "offboard",
        )


def beat(mode: int, status: int = MAV_STATE_ACTIVE, armed: bool = True) -> VehicleStatus:
    return VehicleStatus(armed, mode, status)


def test_px4_modes_and_failsafes() -> None:
    a = Px4Autopilot()
    assert a.offboard_mode() == OFFBOARD_MODE == 6 << 16
    assert a.follows_offboard(beat(OFFBOARD_MODE))
    assert not a.flies_itself(beat(OFFBOARD_MODE))
    for mode in (POSCTL_MODE, LAND_MODE, LOITER_MODE):
        assert a.flies_itself(beat(mode))
        assert not a.follows_offboard(beat(mode))
        assert not a.lost_commands(beat(mode))  # asked for, not a failsafe
    loss = beat(POSCTL_MODE, MAV_STATE_CRITICAL)  # COM_OBL_RC_ACT 0 after COM_OF_LOSS_T
    assert a.in_failsafe(loss)
    assert a.lost_commands(loss)
    assert a.flies_itself(loss)
    assert not a.follows_offboard(beat(OFFBOARD_MODE, MAV_STATE_CRITICAL))
    assert a.crashed(beat(OFFBOARD_MODE, MAV_STATE_EMERGENCY))
    assert a.mode_name(beat(LAND_MODE)) == "auto.land"
    assert a.mode_name(beat(OFFBOARD_MODE)) == "offboard"


def test_ardupilot_modes_and_failsafes() -> None:
    a = ArduPilotAutopilot()
    assert a.offboard_mode() == CopterMode.GUIDED_NOGPS == 20
    for mode in (CopterMode.GUIDED_NOGPS, CopterMode.GUIDED):
        assert a.follows_offboard(beat(mode))
        assert not a.flies_itself(beat(mode))
    for mode in (CopterMode.LAND, CopterMode.LOITER, CopterMode.STABILIZE, CopterMode.RTL):
        assert a.flies_itself(beat(mode))
        assert not a.follows_offboard(beat(mode))
    # GUID_TIMEOUT levels it in the mode: not a mode change, not a lost-commands failsafe
    assert not a.lost_commands(beat(CopterMode.GUIDED_NOGPS))
    assert a.in_failsafe(beat(CopterMode.LAND, MAV_STATE_CRITICAL))
    assert a.crashed(beat(CopterMode.LAND, MAV_STATE_EMERGENCY))
    assert a.mode_name(beat(20)) == "guided_nogps"


def test_the_generic_adapter_keeps_the_emulator_convention() -> None:
    a = GenericAutopilot()
    assert a.follows_offboard(beat(GenericMode.OFFBOARD))
    assert a.lost_commands(beat(GenericMode.FAILSAFE_LAND))
    assert a.flies_itself(beat(GenericMode.HOLD))
    assert a.crashed(beat(GenericMode.CRASHED))
    assert a.arm_refusal(ParamReadings(), None) is None
    assert a.hover_throttle(ParamReadings(), 0.5) is None


GOOD_ARDU = {"GUID_OPTIONS": 8.0, "ATC_ANGLE_BOOST": 0.0, "MOT_THST_HOVER": 0.35}


def ardu_refusal(values: dict[str, float], **kw: object) -> tuple[int, str] | None:
    readings = ParamReadings(values=values, **kw)  # type: ignore[arg-type]
    return ArduPilotAutopilot().arm_refusal(readings, None)


def test_ardupilot_refuses_its_defaults_naming_the_parameter_and_the_value_to_set() -> None:
    assert ardu_refusal(GOOD_ARDU) is None
    assert ardu_refusal({**GOOD_ARDU, "ATC_ANGLE_BOOST": 1.0}) == (
        MAV_RESULT_DENIED,
        "arm refused: ATC_ANGLE_BOOST is 1, set 0",
    )
    assert ardu_refusal({**GOOD_ARDU, "GUID_OPTIONS": 0.0}) == (
        MAV_RESULT_DENIED,
        "arm refused: GUID_OPTIONS is 0, set 8",
    )
    assert ardu_refusal({**GOOD_ARDU, "GUID_OPTIONS": 3.0}) == (
        MAV_RESULT_DENIED,
        "arm refused: GUID_OPTIONS is 3, set 11",
    )
    assert ardu_refusal({**GOOD_ARDU, "GUID_OPTIONS": 11.0}) is None  # other bits are fine
    for _, text in filter(None, [ardu_refusal({**GOOD_ARDU, "ATC_ANGLE_BOOST": 1.0})]):
        assert len(text) <= 50  # one STATUSTEXT


def test_ardupilot_waits_for_its_required_parameters() -> None:
    values = dict(GOOD_ARDU)
    del values["ATC_ANGLE_BOOST"]
    assert ardu_refusal(values) == (
        MAV_RESULT_TEMPORARILY_REJECTED,
        "arm refused: reading ATC_ANGLE_BOOST",
    )
    gone = ardu_refusal(values, unavailable=frozenset({"ATC_ANGLE_BOOST"}))
    assert gone == (MAV_RESULT_DENIED, "arm refused: vehicle has no ATC_ANGLE_BOOST")
    # GUID_TIMEOUT is only informative: not waited for
    assert ardu_refusal(GOOD_ARDU) is None


@pytest.mark.parametrize(
    ("adapter", "param"),
    [(Px4Autopilot(), "MPC_THR_HOVER"), (ArduPilotAutopilot(), "MOT_THST_HOVER")],
)
def test_the_hover_throttle_read_else_configured_else_refused(
    adapter: AutopilotAdapter, param: str
) -> None:
    base = {} if param == "MPC_THR_HOVER" else {"GUID_OPTIONS": 8.0, "ATC_ANGLE_BOOST": 0.0}
    reading = ParamReadings(values=base)
    assert adapter.hover_throttle(reading, 0.5) is None  # still reading: wait
    assert adapter.arm_refusal(reading, 0.5) == (
        MAV_RESULT_TEMPORARILY_REJECTED,
        f"arm refused: reading {param}",
    )
    read = ParamReadings(values={**base, param: 0.37})
    assert adapter.hover_throttle(read, 0.5) == 0.37  # the vehicle's wins
    assert adapter.arm_refusal(read, None) is None
    gone = ParamReadings(values=base, unavailable=frozenset({param}))
    assert adapter.hover_throttle(gone, 0.5) == 0.5
    assert adapter.arm_refusal(gone, 0.5) is None
    assert adapter.hover_throttle(gone, None) is None
    refusal = adapter.arm_refusal(gone, None)
    assert refusal == (MAV_RESULT_DENIED, f"no {param}: set autopilot.hover_throttle")
    assert len(refusal[1]) <= 50
    wild = ParamReadings(values=base, refused={param: 1.5})
    assert adapter.hover_throttle(wild, 0.5) is None
    assert adapter.arm_refusal(wild, 0.5) == (
        MAV_RESULT_DENIED,
        f"arm refused: {param} 1.5 out of range",
    )
