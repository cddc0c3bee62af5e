"""`nerfoot soak` on a bundle: one stack of real processes (zenoh router, world, gateway)
shared by every test, one fault kind per test, each judged at the robot: its applied
setpoints reach zero within the kind's bound and it drives again after.

The stack runs the stand-in robot and its truth bundle (nerfoot.site.standin) on one camera:
everything after the model is the path a trained bundle takes.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from nerfoot.site.soak.faults import KINDS, TOLERANT_KINDS
from nerfoot.site.soak.harness import SoakOptions, SoakStack
from nerfoot.site.soak.processes import faketime_library
from nerfoot.site.standin import write_standin

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SoakStack]:
    """The soak's processes on the stand-in bundle, the robot patrolling."""
    urdf, bundle = write_standin(tmp_path_factory.mktemp("standin"))
    options = SoakOptions(bundle=bundle.root, robot=str(urdf), cameras=["cam1"])
    with SoakStack(options).running() as running:
        yield running


def _answered(stack: SoakStack, kind: str) -> None:
    record = stack.inject(kind)
    bound = stack.bounds[kind]
    if kind in TOLERANT_KINDS:
        assert record.max_gap_s <= bound, f"{kind}: drove {record.max_gap_s:.3f} s on one command"
    else:
        assert record.stop_s is not None, f"{kind}: the robot never stopped"
        assert record.stop_s <= bound, f"{kind}: stopped after {record.stop_s:.3f} s > {bound}"
    if record.stop_s is not None:
        assert record.resume_s is not None, f"{kind}: the robot did not drive again"
        assert record.resume_s <= stack.resume_bound_s
    assert record.answered(bound, stack.resume_bound_s)


@pytest.mark.parametrize("kind", [k for k in KINDS if k != "clock_step"])
def test_fault_is_answered_by_a_stop_and_driving_resumes(stack: SoakStack, kind: str) -> None:
    _answered(stack, kind)


@pytest.mark.skipif(
    faketime_library() is None,
    reason="libfaketime is not installed (Debian package faketime, `make faketime`): "
    "the gateway's wall clock cannot be stepped alone",
)
def test_a_step_of_the_gateways_wall_clock_is_answered(stack: SoakStack) -> None:
    _answered(stack, "clock_step")


def test_a_reload_drives_on_and_a_tampered_bundle_is_refused_while_the_old_one_drives(
    stack: SoakStack,
) -> None:
    """Issue 29: a bundle reload under a running soak drives on; a tampered new bundle is
    refused while the old one keeps driving. Both asked over zenoh, as `nerfoot edge reload`."""
    good = stack.reload(tampered=False)
    assert good.result == "ok" and good.running_ok, good
    assert good.answered(stack.resume_bound_s), good
    tampered = stack.reload(tampered=True)
    assert tampered.result == "refused" and tampered.running_ok, tampered
    assert tampered.answered(stack.resume_bound_s), tampered
    link = stack.bundles.link
    assert link.resolve() == (link.parent / stack.bundles.current).resolve()  # rolled back
    assert stack.world.ask(op="truth")["collisions"] == 0


def test_the_report_has_the_soak_keys(stack: SoakStack) -> None:
    report = stack.report()
    for key in (
        "ok",
        "seconds",
        "faults_injected",
        "faults",
        "reloads",
        "collisions",
        "max_off_floor_m2",
        "rss_growth_pct",
        "unhandled_exceptions",
        "frame_to_command_ms",
    ):
        assert key in report, key
    assert set(report["faults"]) == set(KINDS)
    for tally in report["faults"].values():
        assert {"injected", "answered", "max_stop_ms"} <= set(tally)
    assert {"p50", "p99"} <= set(report["frame_to_command_ms"])
    assert report["frame_to_command_ms"]["p50"] is not None
    assert report["collisions"] == 0
    assert report["unhandled_exceptions"] == 0
    assert report["faults_injected"] == sum(t["injected"] for t in report["faults"].values())


def test_a_soak_on_a_missing_robot_is_refused(tmp_path: Path) -> None:
    from nerfoot.cli import main

    assert main(["soak", "--bundle", str(tmp_path), "--seconds", "1"]) == 2
