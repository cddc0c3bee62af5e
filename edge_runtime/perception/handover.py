"""Best-view control with handover (Robot-Relay's per-camera control is the reference).

Each camera tracks the robot in its own floor frame; one camera at a time controls it.
The controlling camera keeps control while its track is alive, unless another camera's
view is clearly better (hysteresis, so control does not flap between equal views). A view
of the whole robot beats a partial one (cut by the picture's edge, or part hidden behind
furniture: `Observation.whole`) at once, whatever their scores: a partial view's fit drifts
towards the part it still sees, and the pose would jump when control finally left it. Only
a confirmed track takes control: a tentative one may be on a wrong pose.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping

from edge_runtime.perception.tracker import Tracker

log = logging.getLogger(__name__)


class Handover:
    """Chooses which camera controls one robot."""

    def __init__(self, robot: str, hysteresis: float = 1.3) -> None:
        self.robot = robot
        self.hysteresis = hysteresis
        self.camera: str | None = None
        self.handovers = 0

    def choose(
        self,
        trackers: Mapping[str, Tracker],
        scores: Mapping[str, float],
        now: float,
        whole: Mapping[str, bool] | None = None,
    ) -> str | None:
        """The controlling camera now: the current one if alive and not beaten by a whole
        view while its own is partial, nor clearly beaten by a view of the same kind.
        `whole`: camera -> whether its latest view shows the whole robot (default: all do)."""
        alive = {
            c: scores.get(c, 0.0) for c, tr in trackers.items() if tr.alive(now) and tr.confirmed()
        }
        if not alive:
            return self.camera if self.camera in trackers else None

        def complete(c: str | None) -> bool:
            return whole is None or bool(whole.get(c or "", False))

        best = max(alive, key=lambda c: (complete(c), alive[c]))
        cur = self.camera
        if (
            cur in alive
            and complete(cur) >= complete(best)
            and alive[best] <= self.hysteresis * alive[cur]
        ):
            return cur
        if cur != best:
            log.info(
                "robot %s: control handed over %s -> %s",
                self.robot,
                cur,
                best,
                extra={"robot": self.robot, "camera": best},
            )
            if cur is not None:
                self.handovers += 1
            self.camera = best
        return best
