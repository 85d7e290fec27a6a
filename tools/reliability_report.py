"""Regenerates docs/reliability.md: runs the reliability tests and tabulates what each injected,
how much, what survived and what was lost. Run `python tools/reliability_report.py`
(about 3 minutes); a failing test shows as FAILED in the table and makes the exit status 1.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ElementTree
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# test -> (what is injected, how many, what must survive, what may be lost)
ROWS = {
    "tests/test_ground_link.py::test_hostile_datagrams_do_not_disturb_a_hovering_autopilot":
        ("random, truncated, bit-flipped and valid-CRC hostile MAVLink (every message id) at a hovering autopilot",
         "20,000 datagrams (1,000,000 with `vectorpilot bench fuzz`)",
         "every one of 4,000 frames answered; the flight bit for bit the unfuzzed one", "nothing"),
    "tests/test_ground_link.py::test_unknown_and_malformed_commands_get_an_answer_and_the_link_stays_up":
        ("unknown commands, NaN parameters, unflown modes, junk datagrams", "8", "an ACK for each; the link answers after", "nothing"),
    "tests/test_mission_protocol_properties.py::test_the_vehicle_holds_the_old_or_a_complete_new_mission_never_a_mix":
        ("random interleavings of uploads, downloads, clears, cancels, stale items, lost and duplicated messages, timeouts, two tools",
         "300 scripts of up to 80 steps", "the old mission or a complete new one after every step", "nothing"),
    "tests/test_mission_files.py::test_item_checks_name_the_parameter_at_fault":
        ("items with bad frames, negative or NaN hold times, longitudes, distances, altitudes", "6", "the specific MAV_MISSION_RESULT each", "nothing"),
    "tests/test_ground_link.py::test_a_bad_mission_is_refused_with_its_code_and_the_old_one_kept":
        ("an item above the ceiling, then a mission above the geofence", "2 uploads", "INVALID_PARAM7 for each; the old mission kept", "nothing"),
    "tests/test_mission_protocol.py::test_a_silent_ground_tool_gets_re_requests_then_a_cancel_and_the_old_mission_stays":
        ("a ground tool that stops mid-upload", "1", "3 re-requests, OPERATION_CANCELLED, the old mission kept", "nothing"),
    "tests/test_mission_files.py::test_bad_mission_files_are_refused_with_the_line_and_the_reason":
        ("malformed WPL and .plan files", "10 files", "a one-line error with file and line each", "nothing"),
    "tests/test_replay.py::test_a_truncated_log_is_read_up_to_its_last_intact_chunk":
        ("a flight log cut in half; a file that is not MCAP", "2", "every message up to the last intact chunk; a one-line error", "the cut-off half"),
    "tests/test_replay.py::test_a_killed_autopilot_leaves_a_log_readable_to_within_a_second_of_the_kill":
        ("SIGKILL of the autopilot mid-mission", "1", "the log, readable", "at most 1 s of flight before the kill"),
    "tests/test_flight.py::test_an_acknowledged_mission_survives_an_autopilot_restart":
        ("SIGKILL of the autopilot after an acknowledged upload, then a restart", "1", "the mission, item for item; the simulator serves the new process", "nothing"),
    "tests/test_flight.py::test_a_restarted_simulator_is_reported_and_the_autopilot_starts_afresh_on_it":
        ("the simulator killed in the air and started again (its time goes back to 0)", "1",
         "reported; disarmed, estimator reset; armed and flown again on the new simulator", "the flight (by design)"),
    "tests/test_lockstep.py::test_lost_duplicated_and_delayed_packets_do_not_change_a_lockstep_flight":
        ("5% loss both ways, 5% duplication, 1 ms delay on the sim link (lockstep)", "200 frames", "the final state, bit for bit", "nothing"),
    "tests/test_flight.py::test_a_mission_completes_over_a_lossy_late_duplicating_reordering_sim_link[lockstep]":
        ("5% loss, 5% duplication, 20 ms delay, 10 ms jitter (reordering), lockstep", "one mission", "the mission", "nothing"),
    "tests/test_flight.py::test_a_mission_completes_over_a_lossy_late_duplicating_reordering_sim_link[realtime]":
        ("5% loss, 5% duplication, 20 ms delay, 10 ms jitter (reordering), real time", "one mission", "the mission", "nothing"),
    "tests/test_flight.py::test_a_lost_simulator_is_reported_within_half_a_second_and_a_lost_autopilot_gets_its_motors_cut":
        ("the simulator killed; the autopilot killed in the air", "2", "reported within 1 s; motors cut after 0.5 s", "the flight (by design)"),
    "tests/test_flight.py::test_a_lost_ground_link_lands_the_vehicle_when_the_failsafe_says_so":
        ("a ground tool that goes silent in the air (NAV_DLL_ACT = land)", "1", "the vehicle lands and disarms", "nothing"),
    "tests/test_flight.py::test_non_finite_policy_output_mid_flight_hands_over_to_the_pid_and_the_mission_completes":
        ("NaN policy output mid-mission (SYS_FAIL_POLICY)", "1", "the PID in the same tick; the mission", "nothing"),
    "tests/test_flight.py::test_a_gust_that_leaves_the_envelope_switches_to_the_pid_and_the_mission_completes":
        ("a 30 N push for 0.5 s", "1", "the PID while outside the envelope; the mission", "nothing"),
    "tests/test_flight.py::test_a_weak_motor_is_reported_and_the_vehicle_flies_on":
        ("a motor at 60% thrust", "1", "the report (share delivered); the mission", "nothing"),
    "tests/test_flight.py::test_a_faulty_tilt_servo_is_reported_and_the_mission_completes":
        ("the paper's servo fault on the front tilt servo (takes 40% of its commands)", "1",
         "the report naming the servo; the mission", "nothing"),
    "tests/test_flight.py::test_a_motor_failing_in_flight_without_a_control_margin_lands_the_vehicle_under_control":
        ("a motor dropping to 30% thrust in flight (quadcopter)", "1",
         "found within 0.6 s; the PID allocates around it and lands upright below 1 m/s", "the mission (by design)"),
    "tests/test_health.py::test_healthy_servos_are_not_blamed_when_frames_come_late":
        ("every 2nd or 3rd command arriving late (held), policy and PID", "4 flights of 8 s", "no servo blamed", "nothing"),
    "tests/test_ground_link.py::test_a_flooding_ground_station_is_shed_and_the_others_are_still_served":
        ("a second ground station sending bursts of 500 valid requests every 50 ms, real time", "one take-off",
         "the real tool's upload, parameter write, arming and telemetry; the flood shed (over 1,000 datagrams)",
         "only the flood's excess (unaccepted)"),
    "tests/test_ground_link.py::test_one_sender_flooding_the_socket_does_not_delay_another":
        ("200 queued datagrams from one sender ahead of one from another", "201", "the other served second",
         "the flooder's oldest 136 (unaccepted)"),
    "tests/test_sim_server.py::test_a_stall_of_the_simulator_is_not_charged_to_the_autopilot":
        ("the simulator descheduled for 40 ms in real time", "1", "every frame answered in time; no late frame", "nothing"),
    "tests/test_ground_link.py::test_with_a_signing_key_only_signed_messages_command_and_replays_are_refused":
        ("unsigned commands and parameter writes, a replayed signed packet", "4", "all refused and counted; signed ones obeyed", "nothing"),
    "tests/test_ground_link.py::test_every_socket_of_sitl_and_autopilot_binds_to_loopback_by_default":
        ("sitl and autopilot started without an address", "2 processes", "every UDP socket on 127.0.0.1 (read from /proc)",
         "nothing"),
    "tests/test_ground_link.py::test_a_signing_key_readable_by_others_is_refused":
        ("a key file readable by others", "1", "a one-line refusal naming chmod 600", "nothing"),
}


def main() -> int:
    with tempfile.TemporaryDirectory() as folder:
        report = Path(folder) / "junit.xml"
        subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={report}", *ROWS],
                       cwd=ROOT)
        outcomes = {}
        for case in ElementTree.parse(report).getroot().iter("testcase"):
            name = f"{case.get('classname').replace('.', '/')}.py::{case.get('name')}"
            failed = case.find("failure") is not None or case.find("error") is not None
            outcomes[name] = ("FAILED" if failed else "passed", float(case.get("time", 0)))
    lines = ["# Reliability", "",
             "Regenerated by `python tools/reliability_report.py` from the tests it names; every row is a test that "
             "injects the fault into real processes or the real protocol code and asserts the outcome.", "",
             "| test | injected | how many | survived | lost | result |", "|---|---|---|---|---|---|"]
    for test, (injected, count, survived, lost) in ROWS.items():
        cases = [v for k, v in outcomes.items() if k == test or k.startswith(test + "[")]  # parametrised: every case
        result = ("FAILED" if any(r == "FAILED" for r, _ in cases) else "passed") if cases else "not run"
        seconds = sum(t for _, t in cases)
        lines.append(f"| `{test.split('::')[1]}` | {injected} | {count} | {survived} | {lost} | {result} ({seconds:.0f} s) |")
    (ROOT / "docs" / "reliability.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {ROOT / 'docs' / 'reliability.md'}")
    return 0 if "FAILED" not in (ROOT / "docs" / "reliability.md").read_text() and \
        "not run" not in (ROOT / "docs" / "reliability.md").read_text() else 1


if __name__ == "__main__":
    sys.exit(main())
