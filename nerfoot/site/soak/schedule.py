"""The soak's run: faults on a seeded schedule while the robot patrols, then the report.

Every `period_s` a fault is due: the next kind of a round in which every kind comes once,
in an order the seed shuffles. It is injected once the robot drives (`SoakStack.inject`),
so one that waits for a gateway restart starts the next as soon as it is judged. After
each round the bundle is reloaded live (`SoakStack.reload`): a signed new one and a
tampered one in turn.
"""

from __future__ import annotations

import logging
import random
import time
from typing import Any

from nerfoot.site.loop import ROBOT
from nerfoot.site.soak import scrape
from nerfoot.site.soak.faults import KINDS
from nerfoot.site.soak.harness import SoakOptions, SoakStack

log = logging.getLogger(__name__)

FAULT_PERIOD_S = 5.0
"""One fault due every 5 s: more than the issue's one per 6 s, so 1800 s gives > 300."""


def fault_rounds(seed: int) -> Any:
    """Kinds for ever, each round every kind once in a seeded order."""
    rng = random.Random(seed)
    while True:
        kinds = list(KINDS)
        rng.shuffle(kinds)
        yield from kinds


def soak(
    options: SoakOptions, seconds: float, faults: bool, period_s: float = FAULT_PERIOD_S
) -> dict[str, Any]:
    """Run one soak for `seconds` (with faults when `faults`) and return its report."""
    with SoakStack(options).running() as stack:
        end = stack.t0 + seconds
        kinds = fault_rounds(options.seed)
        due = stack.t0 + period_s
        injected = 0
        while (now := time.monotonic()) < end:
            if not faults or now < due:
                time.sleep(min(0.1, max(0.0, end - now)))
                continue
            kind = next(kinds)
            injected += 1
            try:
                stack.inject(kind)
                if injected % len(KINDS) == 0:  # a round done: a reload, tampered every other
                    stack.reload(tampered=injected % (2 * len(KINDS)) == 0)
            except TimeoutError as exc:  # the robot never drove: the soak fails on it
                stack.harness_failures += 1
                log.error(
                    "%s fault or reload not made: %s; the gateway says %s, the last setpoint %s",
                    kind,
                    exc,
                    scrape.robot_status(stack.port, ROBOT),
                    stack.truth.last(),
                )
            due += period_s
        return stack.report()
