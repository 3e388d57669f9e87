"""Telemetry: alert rules and their notifiers, simulated sources, the agent raising alerts."""

from __future__ import annotations

import json
import sys

import pytest

from visavoid.robot.telemetry import (
    AlertMonitor,
    AlertRule,
    CommandNotifier,
    SensorSource,
    TelemetryError,
    WebhookNotifier,
    simulated_readings,
)


def test_alerts_fire_once_per_crossing_and_rearm_when_back_in_range():
    seen = []
    monitor = AlertMonitor(
        [AlertRule("temperature_c", above=40), AlertRule("humidity_pct", below=20, above=90)],
        notifiers=[seen.append],
    )
    series = [(25, 50), (45, 50), (50, 95), (30, 95), (41, 10)]
    counts = [len(monitor.update({"temperature_c": t, "humidity_pct": h}, t_s=i))
              for i, (t, h) in enumerate(series)]  # fmt: skip
    assert counts == [0, 1, 1, 0, 1] and [a.sensor for a in seen] == [
        "temperature_c", "humidity_pct", "temperature_c"]  # fmt: skip
    assert monitor.update({}, t_s=9) == []  # missing readings change nothing


def test_a_failing_notifier_is_logged_and_the_others_still_run(caplog):
    seen = []

    def broken(alert):
        raise OSError("mail server down")

    monitor = AlertMonitor([AlertRule("tvoc_ppb", above=500)], notifiers=[broken, seen.append])
    monitor.update({"tvoc_ppb": 900}, t_s=0)
    assert len(seen) == 1 and "mail server down" in caplog.text


def test_command_and_webhook_notifiers_deliver_the_alert_as_json(tmp_path, webhook):
    out = tmp_path / "alert.json"
    code = f"import sys; open({str(out)!r}, 'w').write(sys.stdin.read())"
    monitor = AlertMonitor([AlertRule("eco2_ppm", above=1000)],
                           notifiers=[CommandNotifier([sys.executable, "-c", code])])  # fmt: skip
    monitor.update({"eco2_ppm": 1500}, t_s=3.0)
    got = json.loads(out.read_text())
    assert got["sensor"] == "eco2_ppm" and got["value"] == 1500 and got["rule"]["above"] == 1000

    url, posted = webhook
    monitor = AlertMonitor([AlertRule("particles_ug_m3", above=35)], [WebhookNotifier(url)])
    monitor.update({"particles_ug_m3": 80.0}, t_s=1.0)
    assert posted and posted[0]["sensor"] == "particles_ug_m3"


def test_rules_and_sources_are_validated():
    with pytest.raises(TelemetryError, match="Did you mean"):
        AlertRule("temprature_c", above=1)
    with pytest.raises(TelemetryError, match="needs `above` or `below`"):
        AlertRule("temperature_c")
    assert AlertRule.from_json({"sensor": "eco2_ppm", "above": "900"}).above == 900.0
    with pytest.raises(TelemetryError, match="an object with 'sensor'"):
        AlertRule.from_json({"sensor": "eco2_ppm", "over": 900})
    with pytest.raises(TelemetryError, match="http"):
        WebhookNotifier("ftp://x")
    with pytest.raises(TelemetryError, match="non-empty list"):
        CommandNotifier([])


def test_a_source_raises_its_reading_near_it_and_only_it():
    leak = SensorSource("tvoc_ppb", 5.0, 5.0, peak=2000.0, radius_m=1.0)
    near, far = simulated_readings(5.0, 5.2, [leak]), simulated_readings(12.0, 5.0, [leak])
    assert near["tvoc_ppb"] > 1900 and far["tvoc_ppb"] == pytest.approx(50.0)
    assert near["eco2_ppm"] == far["eco2_ppm"] == 420.0


@pytest.mark.slow
def test_the_agent_raises_an_alert_when_the_robot_drives_into_a_plume():
    from tests.robot.test_link import _free_address

    from visavoid.robot.agent import RobotAgent, SimBackend
    from visavoid.robot.link import AgentLink
    from visavoid.sim.worlds import make_world

    world = make_world("corridor", 0)
    x, y, _ = world.starts[0]
    plume = SensorSource("eco2_ppm", x + 1.0, y, peak=3000.0, radius_m=0.5)
    backend = SimBackend(world, "pioneer", start=0, sources=[plume])
    seen = []
    monitor = AlertMonitor([AlertRule("eco2_ppm", above=1500)], notifiers=[seen.append])
    with AgentLink(_free_address()) as link:
        from visavoid.robot.interfaces import Command

        # as if one command came and the watchdog were long: drive on without a client
        agent = RobotAgent(backend, link, monitor=monitor, watchdog_s=1000.0)
        agent.watchdog.feed()
        agent.command = Command(0.3, 0.0)
        for _ in range(60):
            agent.step()
            if seen:
                break
    backend.close()
    assert seen and seen[0].value > 1500
    assert abs(backend.obs.truth.pose[0] - (x + 1.0)) < 0.8  # raised near the plume
