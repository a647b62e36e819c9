"""The vehicles and their control: what runs on the USV and the AUV.

- :mod:`~optnav.navigation.kinematics`: the AUV and USV models (eqs. 1-3) and their limits;
- :mod:`~optnav.navigation.control`: the sliding-mode heading laws (8)-(10), NL1 and NL2 (15);
- :mod:`~optnav.navigation.ratebound`: the rate bound ``h`` a USV's speed range allows;
- :mod:`~optnav.navigation.tracking`: the speed tracker that turns ``D(t)`` into a speed command.
"""

from __future__ import annotations

from optnav.navigation.kinematics import AUV, USV
from optnav.navigation.ratebound import SpeedRateBound
from optnav.navigation.tracking import TrackingConfig

__all__ = ["AUV", "USV", "SpeedRateBound", "TrackingConfig"]
