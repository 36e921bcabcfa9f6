"""map_server PGM/YAML files: writing like map_saver, reading like map_server."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from tb_explore.core.mapserver import MapFileError, read_map, read_pgm, write_map
from tb_explore.msgs import Header, MapMetaData, OccupancyGrid, Pose2D


def make_grid(data: np.ndarray, origin: tuple[float, float] = (-1.0, -2.0)) -> OccupancyGrid:
    h, w = data.shape
    info = MapMetaData(0.05, w, h, Pose2D(origin[0], origin[1], 0.0))
    return OccupancyGrid(Header(stamp=1.0, frame_id="map"), info, data.astype(np.int8))


def test_write_files_and_yaml_fields(tmp_path: Path) -> None:
    """The yaml names the image relatively and carries map_saver's fields."""
    grid = make_grid(np.full((4, 6), -1))
    pgm, yml = write_map(tmp_path / "sub" / "run_map", grid)
    assert pgm.name == "run_map.pgm" and yml.name == "run_map.yaml"
    assert pgm.read_bytes().startswith(b"P5\n")
    meta = yaml.safe_load(yml.read_text())
    assert meta["image"] == "run_map.pgm"
    assert meta["resolution"] == pytest.approx(0.05)
    assert meta["origin"] == pytest.approx([-1.0, -2.0, 0.0])
    assert meta["negate"] == 0
    assert meta["occupied_thresh"] == pytest.approx(0.65)
    assert meta["free_thresh"] == pytest.approx(0.196)


@pytest.mark.parametrize(
    ("value", "pixel", "klass"),
    [
        (-1, 205, -1),
        (0, 254, 0),
        (19, 254, 0),
        (20, 205, -1),
        (50, 205, -1),
        (64, 205, -1),
        (65, 0, 100),
        (100, 0, 100),
    ],
)
def test_value_thresholds(tmp_path: Path, value: int, pixel: int, klass: int) -> None:
    """Values map to 254/205/0 with the 0.196/0.65 thresholds and read back as classes."""
    pgm, yml = write_map(tmp_path / "m", make_grid(np.full((2, 3), value)))
    pix, maxval = read_pgm(pgm)
    assert maxval == 255
    assert (pix == pixel).all()
    assert (read_map(yml).classes == klass).all()


def test_round_trip_orientation_and_origin(tmp_path: Path) -> None:
    """A cell at high y appears in the top rows of the file and reads back in place."""
    data = np.full((10, 8), 0)
    data[9, 2] = 100  # highest row (largest y), column 2
    data[0, :] = -1  # lowest row unknown
    pgm, yml = write_map(tmp_path / "m", make_grid(data, origin=(0.5, -3.25)))
    pix, _ = read_pgm(pgm)
    assert pix[0, 2] == 0  # file row 0 = top = highest y
    assert (pix[-1] == 205).all()
    loaded = read_map(yml)
    expected = np.where(data >= 65, 100, np.where(data < 0, -1, 0))
    assert (loaded.classes == expected).all()
    assert loaded.resolution == pytest.approx(0.05)
    assert loaded.origin == pytest.approx((0.5, -3.25, 0.0))


def test_read_p2_with_comments_and_negate(tmp_path: Path) -> None:
    """ASCII PGMs with comments load; negate 1 flips the meaning of pixel values."""
    (tmp_path / "a.pgm").write_text(
        "P2\n# a comment\n3 2 # trailing\n# another\n255\n0 254 205\n255 0 100\n"
    )
    (tmp_path / "a.yaml").write_text(
        "image: a.pgm\nresolution: 0.1\norigin: [1, 2, 0]\nnegate: 1\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    m = read_map(tmp_path / "a.yaml")
    # negate 1: p = pixel / 255; file rows are flipped so row 0 is the bottom file row
    assert m.classes.tolist() == [[100, 0, -1], [0, 100, 100]]
    assert m.origin == pytest.approx((1.0, 2.0, 0.0))


def test_read_p5_16bit(tmp_path: Path) -> None:
    """A 16-bit P5 scales by maxval."""
    pix = np.array([[0, 65535]], dtype=">u2")
    (tmp_path / "b.pgm").write_bytes(b"P5\n2 1\n65535\n" + pix.tobytes())
    (tmp_path / "b.yaml").write_text("image: b.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    assert read_map(tmp_path / "b.yaml").classes.tolist() == [[100, 0]]


def test_missing_image_is_a_user_error(tmp_path: Path) -> None:
    """A yaml pointing at a missing image raises MapFileError."""
    (tmp_path / "c.yaml").write_text("image: nope.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFileError):
        read_map(tmp_path / "c.yaml")
    (tmp_path / "d.pgm").write_bytes(b"P6\n1 1\n255\n\x00\x00\x00")
    with pytest.raises(MapFileError):
        read_pgm(tmp_path / "d.pgm")
