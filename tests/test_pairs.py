"""rslpf.data.pairs: the training targets agree with the satellite crop (the core convention)."""

from __future__ import annotations

import numpy as np
import pytest
from landmark_scene import landmark_drive, landmark_map

from rslpf.data.drive import Drive
from rslpf.data.pairs import PairBank, PairConfig, PairDataset, make_pairs
from rslpf.errors import ConfigError, DataFormatError
from rslpf.maps.satellite import SatelliteMap


# World x, y (m), each at a map pixel centre so that the dots are exact.
def centroid(img: np.ndarray, near: np.ndarray, radius: int = 6) -> np.ndarray:
    """Intensity-weighted centroid (row, col) within ``radius`` px of the pixel ``near``."""
    rr, cc = np.mgrid[: img.shape[0], : img.shape[1]]
    w = np.where((np.abs(rr - near[0]) <= radius) & (np.abs(cc - near[1]) <= radius), img, 0.0)
    return np.array([(w * rr).sum(), (w * cc).sum()]) / w.sum()


def peak(img: np.ndarray) -> np.ndarray:
    return np.array(np.unravel_index(np.argmax(img), img.shape))


class TestPairs:
    @pytest.mark.parametrize("size", [96, 97])
    def test_shifted_target_overlays_the_crop(self, size: int) -> None:
        cfg = PairConfig(size=size, resolution=1.0, pairs_per_scan=4, motion_compensation=False)
        pairs = make_pairs(landmark_drive(), 0, np.random.default_rng(3), cfg)
        for p in pairs:
            sat = p["satellite"][0]
            shifted = p["target_shifted"]
            # The brightest landmark sits at the same crop pixel in both images.
            np.testing.assert_allclose(centroid(shifted, peak(sat)), centroid(sat, peak(sat)), atol=0.35)
            assert np.abs(p["offset"]).max() <= cfg.max_offset_m
            assert abs(p["prior_heading"] - p["true_heading"]) <= cfg.max_heading_offset

    def test_map_frame_labels_take_out_the_maps_georeferencing_error(self) -> None:
        """A map whose content sits 3 m east and 2 m south of where its georeference says, as its
        meta records: with map-frame labels the shifted target still overlays the crop; with
        world-frame labels it is off by that error."""
        shift = np.array([3.0, -2.0])
        base = landmark_map()
        g = base.georef
        # content moved by the error: a world point p shows where the georeference puts p + shift
        moved = np.roll(base.image, (int(-shift[1] / g.resolution), int(shift[0] / g.resolution)), axis=(0, 1))
        meta = {"georef_error": {"dx_m": shift[0], "dy_m": shift[1], "dtheta_rad": 0.0, "centre_xy": [500.0, 500.0]}}
        drive = landmark_drive()
        drive = Drive(**{**drive.__dict__, "satellite": SatelliteMap(moved, g, source="shifted", meta=meta)})
        for frame, expected_px in (("map", 0.0), ("world", np.hypot(*shift))):
            cfg = PairConfig(size=96, resolution=1.0, pairs_per_scan=3, motion_compensation=False, label_frame=frame)
            for p in make_pairs(drive, 0, np.random.default_rng(3), cfg):
                sat, shifted = p["satellite"][0], p["target_shifted"]
                miss = centroid(shifted, peak(sat), radius=8) - centroid(sat, peak(sat))
                assert np.hypot(*miss) == pytest.approx(expected_px, abs=0.5)
        with pytest.raises(ConfigError):
            PairConfig(label_frame="body")

    def test_bank_round_trip(self, tmp_path) -> None:
        cfg = PairConfig(size=64, resolution=1.0, pairs_per_scan=2, motion_compensation=False)
        bank = PairBank.build([landmark_drive()], 2, tmp_path / "bank.npz", cfg, seed=5, progress=False)
        assert len(bank) == 4 and bank.meta["seed"] == 5
        item = PairDataset(bank)[1]
        assert item["radar"].shape == (1, 64, 64) and item["satellite"].shape == (3, 64, 64)
        sat, shifted = item["satellite"][0].numpy(), item["target_shifted"][0].numpy()
        np.testing.assert_allclose(centroid(shifted, peak(sat)), centroid(sat, peak(sat)), atol=0.35)
        again = PairBank.build([landmark_drive()], 2, tmp_path / "b2.npz", cfg, seed=5, progress=False)
        np.testing.assert_array_equal(again.arrays["offset"], bank.arrays["offset"])

    def test_banks_merge_and_refuse_other_geometry(self, tmp_path) -> None:
        cfg = PairConfig(size=64, resolution=1.0, pairs_per_scan=2, motion_compensation=False)
        a = PairBank.build([landmark_drive()], 2, tmp_path / "a.npz", cfg, seed=5, progress=False)
        b = PairBank.build([landmark_drive()], 1, tmp_path / "b.npz", cfg, seed=6, progress=False)
        assert PairBank.open(str(a.path)).meta == a.meta
        merged = PairBank.open([a.path, b.path])
        assert len(merged) == 6 and merged.meta["samples"] == 6 and merged.meta["seed"] == [5, 6]
        assert len(merged.meta["drives"]) == 2
        np.testing.assert_array_equal(merged.arrays["radar"][4:], b.arrays["radar"])
        other = PairBank.build(
            [landmark_drive()],
            1,
            tmp_path / "c.npz",
            PairConfig(size=32, resolution=1.0, motion_compensation=False),
            seed=7,
            progress=False,
        )
        with pytest.raises(DataFormatError, match="differs"):
            PairBank.open([a.path, other.path])
