"""Environmental telemetry (the FumeBot paper's Appendix A.2): sensor readings, alert
thresholds that call a notifier, and simulated sources placed in a world.

Sensors, with their units in their names: `temperature_c`, `humidity_pct`,
`pressure_hpa`, `particles_ug_m3` (PM2.5), `eco2_ppm`, `tvoc_ppb`.

>>> monitor = AlertMonitor([AlertRule("eco2_ppm", above=1000)])
>>> monitor.update({"eco2_ppm": 800}, t_s=0.0), len(monitor.update({"eco2_ppm": 1200}, t_s=1.0))
([], 1)
>>> monitor.update({"eco2_ppm": 1300}, t_s=2.0)  # still high: no new alert
[]
"""

from __future__ import annotations

import json
import logging
import math
import subprocess
import urllib.request
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

from visavoid.errors import VisavoidError

log = logging.getLogger("visavoid.telemetry")

#: sensor -> (ambient value, plausible range) of the simulated readings
SENSORS: dict[str, tuple[float, tuple[float, float]]] = {
    "temperature_c": (21.0, (-40.0, 125.0)),
    "humidity_pct": (45.0, (0.0, 100.0)),
    "pressure_hpa": (1013.0, (300.0, 1100.0)),
    "particles_ug_m3": (8.0, (0.0, 1000.0)),
    "eco2_ppm": (420.0, (400.0, 60000.0)),
    "tvoc_ppb": (50.0, (0.0, 60000.0)),
}


class TelemetryError(VisavoidError, ValueError):
    """A bad alert rule, sensor name or notifier setting."""


def _sensor(name: str) -> str:
    if name not in SENSORS:
        from visavoid._validation import did_you_mean

        raise TelemetryError(str(did_you_mean("Sensor", name, SENSORS)).strip("'\""))
    return name


@dataclass(frozen=True)
class AlertRule:
    """Alert when `sensor` reads above `above` or below `below` (either may be None)."""

    sensor: str
    above: float | None = None
    below: float | None = None

    def __post_init__(self) -> None:
        _sensor(self.sensor)
        if self.above is None and self.below is None:
            raise TelemetryError(f"The alert rule for {self.sensor} needs `above` or `below`.")
        for v in (self.above, self.below):
            if v is not None and not math.isfinite(v):
                raise TelemetryError(f"Alert thresholds must be finite; got {v}.")

    def violated(self, value: float) -> bool:
        return (self.above is not None and value > self.above) or (
            self.below is not None and value < self.below
        )

    @classmethod
    def from_json(cls, obj) -> AlertRule:
        """From `{"sensor": ..., "above": ..., "below": ...}` (settings files, the UI)."""
        if not isinstance(obj, dict) or set(obj) - {"sensor", "above", "below"}:
            raise TelemetryError(
                f"An alert rule is an object with 'sensor' and 'above' and/or 'below'; got {obj!r}."
            )
        try:
            return cls(
                obj["sensor"],
                None if obj.get("above") is None else float(obj["above"]),
                None if obj.get("below") is None else float(obj["below"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise TelemetryError(f"Bad alert rule {obj!r} ({exc}).") from None


@dataclass(frozen=True)
class Alert:
    """A threshold crossed: what, when, the reading and the rule."""

    sensor: str
    value: float
    t_s: float
    rule: AlertRule

    def to_json(self) -> dict:
        return {"sensor": self.sensor, "value": self.value, "t_s": self.t_s,
                "rule": asdict(self.rule)}  # fmt: skip


class AlertMonitor:
    """Raise an alert when a rule becomes violated (once, until the reading is back in
    range), and hand it to the notifiers.

    Args:
        rules: the alert rules.
        notifiers: callables taking an `Alert`; a failing notifier is logged, not raised.
    """

    def __init__(self, rules: Sequence[AlertRule], notifiers: Sequence[Callable] = ()):
        self.rules, self.notifiers = list(rules), list(notifiers)
        self.active: set[int] = set()
        self.history: list[Alert] = []

    def update(self, readings: dict[str, float], *, t_s: float) -> list[Alert]:
        """New alerts for these readings (sensors a rule names but the readings lack are
        left as they were)."""
        raised = []
        for i, rule in enumerate(self.rules):
            if rule.sensor not in readings:
                continue
            value = float(readings[rule.sensor])
            if rule.violated(value):
                if i not in self.active:
                    self.active.add(i)
                    raised.append(Alert(rule.sensor, value, t_s, rule))
            else:
                self.active.discard(i)
        for alert in raised:
            self.history.append(alert)
            log.warning("ALERT %s = %g at %.1f s", alert.sensor, alert.value, alert.t_s)
            for notify in self.notifiers:
                try:
                    notify(alert)
                except Exception as exc:  # a notifier must not take the robot down
                    log.error("notifier %r failed: %s", notify, exc)
        return raised


class CommandNotifier:
    """Run a command for each alert, the alert as JSON on its standard input (no shell)."""

    def __init__(self, argv: Sequence[str], *, timeout_s: float = 10.0):
        if not argv or not all(isinstance(a, str) for a in argv):
            raise TelemetryError("The notifier command must be a non-empty list of strings.")
        self.argv, self.timeout_s = list(argv), timeout_s

    def __call__(self, alert: Alert) -> None:
        subprocess.run(self.argv, input=json.dumps(alert.to_json()).encode(),
                       timeout=self.timeout_s, check=True)  # fmt: skip


class WebhookNotifier:
    """POST each alert as JSON to an http(s) URL."""

    def __init__(self, url: str, *, timeout_s: float = 5.0):
        if not url.startswith(("http://", "https://")):
            raise TelemetryError(f"A webhook URL starts with http:// or https://; got {url!r}.")
        self.url, self.timeout_s = url, timeout_s

    def __call__(self, alert: Alert) -> None:
        request = urllib.request.Request(
            self.url,
            data=json.dumps(alert.to_json()).encode(),
            headers={"Content-Type": "application/json"},
            method="POST",
        )
        with urllib.request.urlopen(request, timeout=self.timeout_s) as reply:
            reply.read()


@dataclass(frozen=True)
class SensorSource:
    """A simulated source in a world: at distance d its sensor reads ambient + `peak`
    exp(-d² / 2 `radius_m`²) (a gas leak, a hot machine)."""

    sensor: str
    x_m: float
    y_m: float
    peak: float
    radius_m: float = 1.5

    def __post_init__(self) -> None:
        _sensor(self.sensor)
        if not self.radius_m > 0:
            raise TelemetryError(f"A source's radius must be above 0 m; got {self.radius_m}.")


def simulated_readings(x_m: float, y_m: float, sources: Sequence[SensorSource] = ()) -> dict:
    """Every sensor's reading at (x, y): ambient plus the sources, clipped to its range."""
    out = {}
    for name, (ambient, (low, high)) in SENSORS.items():
        value = ambient
        for s in sources:
            if s.sensor == name:
                d2 = (x_m - s.x_m) ** 2 + (y_m - s.y_m) ** 2
                value += s.peak * math.exp(-d2 / (2 * s.radius_m**2))
        out[name] = min(max(value, low), high)
    return out


__all__ = [
    "SENSORS",
    "Alert",
    "AlertMonitor",
    "AlertRule",
    "CommandNotifier",
    "SensorSource",
    "TelemetryError",
    "WebhookNotifier",
    "simulated_readings",
]
