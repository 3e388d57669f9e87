"""Expert drivers: policies that may read simulator truth or the laser."""

from __future__ import annotations

import numpy as np


def read_scan(obs, angles_rad: np.ndarray, owner: str) -> np.ndarray:
    """The laser scan of `obs` (or, without a laser, the simulator's truth scan), float64.

    Raises:
        ValueError: `obs` has neither, or the scan does not have one range per angle.
    """
    scan = obs.laser_m if obs.laser_m is not None else (obs.truth.scan_m if obs.truth else None)
    if scan is None:
        raise ValueError(
            f"{owner} needs a laser scan (obs.laser_m) or simulator truth "
            "(obs.truth.scan_m); this observation has neither."
        )
    scan = np.asarray(scan, np.float64)
    if scan.shape != np.shape(angles_rad):
        raise ValueError(
            f"Scan has {scan.shape[0]} beams, but {owner} was made for {len(angles_rad)}."
        )
    return scan
