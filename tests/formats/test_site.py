"""The site file, the marker layout and the track log: round trips, and bad input as one
line naming the file and the field."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from nerfoot.errors import InputError
from nerfoot.formats.markers import load_markers
from nerfoot.formats.site import Residuals, Site, SiteCamera, load_site, write_site
from nerfoot.formats.tracks import TrackRecord, read_track_log
from nerfoot.geometry import Pose2D

pytestmark = pytest.mark.gateway


def _site() -> Site:
    residuals = Residuals(
        rms_m=0.01, max_m=0.03, inliers=90, correspondences=95, spread_m=0.6, yaw_rms_deg=1.1
    )
    return Site(
        cameras={
            "cam1": SiteCamera.of(Pose2D(0.0, 0.0, 0.0), "reference"),
            "cam2": SiteCamera.of(
                Pose2D(0.8, 0.2, math.radians(30.0)), "tracks", via="cam1", residuals=residuals
            ),
        }
    )


def test_a_site_file_round_trips_and_maps_poses_both_ways(tmp_path: Path) -> None:
    path = tmp_path / "site.toml"
    write_site(path, _site())
    site = load_site(path)
    assert site == _site()
    assert path.read_text().startswith('"format" = "nerfoot-site/1"')
    pose = Pose2D(1.0, -0.5, 0.3)
    there = site.to_site("cam2", pose)
    assert math.isclose(there.yaw, 0.3 + math.radians(30.0))
    back = site.to_floor("cam2", there)
    assert math.hypot(back.x - pose.x, back.y - pose.y) < 1e-12


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('format = "nerfoot-site/2"\n', "site.toml: format: unknown format"),
        (
            'format = "nerfoot-site/1"\n[cameras]\ncam1 = {x = 0, y = 0, yaw_deg = 0, '
            'method = "reference", z = 1}\n',
            "site.toml: cameras.cam1.z: Extra inputs are not permitted",
        ),
        (
            'format = "nerfoot-site/1"\n[cameras]\ncam1 = {x = nan, y = 0, yaw_deg = 0, '
            'method = "manual"}\n',
            "site.toml: cameras.cam1.x:",
        ),
        ("format = \n", "site.toml: not valid TOML"),
    ],
)
def test_a_bad_site_file_is_one_line_naming_file_and_field(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "site.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        load_site(path)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_camera_not_in_the_site_is_named() -> None:
    with pytest.raises(InputError, match=r"cameras\.cam9: camera 'cam9' is not registered"):
        _site().to_site("cam9", Pose2D(0.0, 0.0, 0.0))


def test_marker_layouts_are_checked_against_their_dictionary(tmp_path: Path) -> None:
    path = tmp_path / "markers.toml"
    path.write_text(
        'format = "nerfoot-markers/1"\n[markers]\n'
        "3 = {x = 1.0, y = 0.5, yaw_deg = 90, side_m = 0.2}\n"
    )
    marker = load_markers(path).markers[3]
    # top-left corner first: the marker's x axis points along site y at yaw 90
    assert [round(v, 9) for v in marker.corners()[0]] == [0.9, 0.4]
    path.write_text('format = "nerfoot-markers/1"\n[markers]\n50 = {x = 0, y = 0, side_m = 0.2}\n')
    with pytest.raises(InputError, match=r"markers\.toml: markers\.50: not in 4x4_50"):
        load_markers(path)
    path.write_text(
        'format = "nerfoot-markers/1"\ndictionary = "3x3_9"\n'
        "[markers]\n1 = {x = 0, y = 0, side_m = 1}\n"
    )
    with pytest.raises(InputError, match="dictionary: Value error, OpenCV has no ArUco"):
        load_markers(path)


def test_a_track_log_names_its_bad_line_and_skips_an_unfinished_last_one(tmp_path: Path) -> None:
    record = TrackRecord(t=1.5, camera="cam1", robot="r1", x=0.1, y=0.2, yaw=0.3, confidence=0.9)
    path = tmp_path / "tracks.jsonl"
    path.write_text(record.line() + record.line() + '{"t": 2.0, "cam')
    assert read_track_log(path) == [record, record]
    path.write_text(record.line() + '{"t": 2.0}\n')
    with pytest.raises(InputError, match=r"tracks\.jsonl: line 2\.camera: Field required"):
        read_track_log(path)
