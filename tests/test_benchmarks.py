"""benchmarks/compare.py and benchmarks/speed.py on a tiny case: a random-init tiny RSL-Net
exported to tmp_path, the landmark world of test_pairs (3 frames), outputs in tmp_path."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from landmark_scene import landmark_map, landmark_scan
from tiny_net import TINY

from rslpf.baselines.common import BaselineConfig
from rslpf.baselines.registry import METHODS, build_baseline, export_baseline
from rslpf.data.drive import Drive
from rslpf.errors import ConfigError
from rslpf.geometry import relative
from rslpf.net.checkpoint import export_weights
from rslpf.net.rslnet import RSLNet

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import canny_cv_check  # noqa: E402
import compare  # noqa: E402
import fixed_lag  # noqa: E402
import heading_search  # noqa: E402
import prior_box  # noqa: E402
import speed  # noqa: E402


def three_frame_drive() -> Drive:
    """The landmark world driven for three frames (0.25 s apart), GNSS = truth."""
    poses = np.array([[500.0, 500.0, 0.7], [502.0, 501.0, 0.75], [504.0, 502.2, 0.8]])
    odometry = np.vstack([np.zeros(3), relative(poses[:-1], poses[1:])])
    return Drive(
        name="landmarks",
        timestamps=np.array([0, 250_000, 500_000]),
        poses=poses,
        gnss=poses[:, :2],
        gnss_sigma=np.ones(3),
        odometry=odometry,
        satellite=landmark_map(),
        scan_source=lambda i: landmark_scan(poses[i]),
    )


@pytest.fixture(scope="module")
def weights(tmp_path_factory) -> dict[str, Path]:
    """A tiny RSL-Net and a tiny direct-regression baseline, random init, exported."""
    folder = tmp_path_factory.mktemp("weights")
    torch.manual_seed(0)
    export_weights(RSLNet(TINY), folder / "rslnet.pt", {"name": "tiny-random", "heading_mode": "top2+volume"})
    base = folder / "baselines"
    cfg = BaselineConfig(
        method="direct_regression",
        net=TINY,
        head_base_channels=4,
        head_max_channels=8,
        head_num_down=3,
        head_fc_width=8,
    )
    export_baseline(build_baseline(cfg), base / "direct_regression.pt", {"method": "direct_regression"})
    return {"rslnet": folder / "rslnet.pt", "baselines": base}


def tiny_config(weights: dict[str, Path], out: Path, **kw) -> compare.CompareConfig:
    return compare.CompareConfig(
        drives=("landmarks",),
        out=str(out),
        every=1,
        weights=str(weights["rslnet"]),
        baseline_dir=str(weights["baselines"]),
        methods=("rslnet", "rslnet_argmax", "canny_cv", "direct_regression", "pix2pix"),
        canny_config=str(out / "no_such_canny.json"),
        canny_size=64,
        canny_resolution=1.0,
        particles=50,
        figures=1,
        batch_size=2,
        threads=1,
        **kw,
    )


def run(cfg: compare.CompareConfig) -> dict:
    drive = three_frame_drive()
    return compare.run_compare(cfg, loader=lambda name: drive)


class TestCompare:
    def test_outputs_rows_and_cache(self, weights, tmp_path, monkeypatch) -> None:
        cfg = tiny_config(weights, tmp_path)
        res = run(cfg)
        rows = res["drives"]["landmarks"]["rows"]
        assert list(rows) == [
            "rslnet",
            "rslnet_argmax",
            "pix2pix",
            "direct_regression",
            "canny_cv",  # paper's order
            "prior",
            "gnss",
            "odometry",
            "particle_filter",
            "smoother",
        ]
        assert rows["pix2pix"]["status"] == "not trained"
        for name in ("rslnet", "rslnet_argmax", "canny_cv", "direct_regression", "particle_filter", "smoother"):
            r = rows[name]
            assert r["status"] == "ok" and r["frames"] == 3 and r["e_xy_mean"] >= 0, name
            assert len(r["ratio_under_threshold"]) == len(r["ratio_thresholds_m"])
            assert r["cached"] is False
        # GNSS equals the truth here: zero position error.
        assert rows["gnss"]["e_xy_max"] == pytest.approx(0.0, abs=1e-9)
        # every per-frame method saw the same priors
        pred_dir = tmp_path / "predictions" / "landmarks"
        priors = [np.load(pred_dir / f"{m}.npz")["priors"] for m in ("rslnet", "canny_cv", "direct_regression")]
        np.testing.assert_array_equal(priors[0], priors[1])
        np.testing.assert_array_equal(priors[0], priors[2])
        assert not (pred_dir / "pix2pix.npz").exists() and (pred_dir / "pipeline.npz").is_file()
        # the weights' heading mode (2 candidates, then the volume) and the paper's argmax: two predictions
        assert json.loads(str(np.load(pred_dir / "rslnet.npz")["key"]))["heading_mode"] == "top2+volume"
        assert json.loads(str(np.load(pred_dir / "rslnet_argmax.npz")["key"]))["heading_mode"] == "argmax"
        for name in (
            "results.md",
            "results.json",
            "config.json",
            "ratio_landmarks.png",
            "histogram_rslnet_landmarks.png",
            "trajectory_landmarks.png",
        ):
            assert (tmp_path / name).stat().st_size > 0, name
        assert list(tmp_path.glob("frame_landmarks_*.png"))
        md = (tmp_path / "results.md").read_text()
        for label in (
            "RSL-Net",
            "Canny edges + CV",
            "direct regression",
            "particle filter",
            "smoother",
            "GNSS alone",
            "odometry alone",
        ):
            assert f"| {label} |" in md, label
        assert "| Pix2Pix | not trained |" in md
        saved = json.loads((tmp_path / "results.json").read_text())
        assert saved["config"]["prior_seed"] == 0
        assert json.loads((tmp_path / "config.json").read_text())["canny_cv_source"] == "defaults"

        # Second run: every prediction file is reused, scores identical.
        stamps = {p.name: p.stat().st_mtime_ns for p in pred_dir.iterdir()}
        again = run(cfg)["drives"]["landmarks"]["rows"]
        assert all(r.get("cached", True) for r in again.values())  # (not-trained and prior rows have none)
        assert {p.name: p.stat().st_mtime_ns for p in pred_dir.iterdir()} == stamps
        assert again["rslnet"]["e_xy_mean"] == pytest.approx(rows["rslnet"]["e_xy_mean"])
        # predictions made by other code (the rslpf package or common.py edited) are recomputed
        assert json.loads(str(np.load(pred_dir / "pipeline.npz")["key"]))["code"] == compare.code_digest()
        with monkeypatch.context() as m:
            m.setattr(compare, "code_digest", lambda: "edited")
            edited = run(replace(cfg, methods=("canny_cv",)))["drives"]["landmarks"]["rows"]
        assert edited["canny_cv"]["cached"] is False and edited["smoother"]["cached"] is False
        # --overwrite recomputes; another seed (other priors) does too.
        fresh = run(replace(cfg, overwrite=True))["drives"]["landmarks"]["rows"]
        assert not any(r.get("cached", False) for r in fresh.values())
        # the prior row scores the priors themselves: its errors bound the offsets drawn
        assert rows["prior"]["e_x_mean"] > 0 and rows["prior"]["e_xy_max"] <= np.hypot(21.66, 21.66)
        other = run(replace(cfg, seed=1, pipeline=False))["drives"]["landmarks"]["rows"]
        assert other["rslnet"]["cached"] is False and "smoother" not in other

    def test_train_missing_and_tuned_canny(self, weights, tmp_path) -> None:
        from rslpf.data.pairs import PairBank, PairConfig

        pc = PairConfig(size=TINY.image_size, resolution=TINY.resolution, pairs_per_scan=2, motion_compensation=False)
        bank = PairBank.build([three_frame_drive()], 2, tmp_path / "bank.npz", pc, seed=5, progress=False)
        canny = tmp_path / "canny_cv_check.json"
        tuned = {
            "config": {"blur_sigma_px": 0.8, "spread_sigma_px": 2.5},
            "size": 48,
            "resolution": 1.25,
            "tuned_on": ["urban:2000"],
        }
        canny.write_text(json.dumps(tuned))
        cfg = replace(
            tiny_config(weights, tmp_path / "out"),
            methods=("canny_cv", "rs_regression"),
            pipeline=False,
            baseline_dir=str(tmp_path / "none"),
            train_missing=True,
            train_bank=str(bank.path),
            val_bank=str(bank.path),
            train_steps=2,
            train_minutes=1.0,
            canny_config=str(canny),
        )
        rows = run(cfg)["drives"]["landmarks"]["rows"]
        assert list(rows) == ["rs_regression", "canny_cv", "prior"]
        trained = tmp_path / "out" / "train" / "rs_regression" / "weights.pt"
        assert rows["rs_regression"]["status"] == "ok" and rows["rs_regression"]["weights"] == str(trained)
        config = json.loads((tmp_path / "out" / "config.json").read_text())
        assert config["canny_cv"]["blur_sigma_px"] == 0.8 and "urban:2000" in config["canny_cv_source"]
        assert (config["canny_cv_size"], config["canny_cv_resolution"]) == (48, 1.25)
        # the matcher searches RSL-Net's space, not its own default
        assert config["canny_cv"]["search_radius_m"] == TINY.correlation.search_radius_m
        # without --train-missing the trained weights are found again
        again = run(replace(cfg, train_missing=False))["drives"]["landmarks"]["rows"]
        assert again["rs_regression"]["cached"] is True

    def test_cli_errors_and_quick_default_out(self, tmp_path, capsys) -> None:
        assert compare.parse_args(["--quick"]).out.endswith("results/quick")
        imagery = tmp_path / "ox.tif"
        imagery.write_bytes(b"")
        cfg = compare.parse_args(["--drives", "/data/oxford_01", "--satellite", f"/data/oxford_01={imagery}"])
        assert cfg.satellites == (("/data/oxford_01", str(imagery)),) and cfg.out.endswith("results")
        assert compare.main(["--satellite", "no-equals-sign"]) == 2
        code = compare.main(["--weights", str(tmp_path / "missing.pt"), "--out", str(tmp_path)])
        assert code == 2 and "missing.pt" in capsys.readouterr().err

    def test_unknown_method_is_refused(self, weights, tmp_path) -> None:
        with pytest.raises(compare.ConfigError, match="nonsense"):
            run(replace(tiny_config(weights, tmp_path), methods=("nonsense",)))

    def test_every_learned_method_has_a_label(self) -> None:
        assert set(METHODS) <= set(compare.LABELS)


class TestSpeed:
    def test_quick_json_keys(self, tmp_path) -> None:
        net_json = tmp_path / "tiny.json"
        net_json.write_text(json.dumps(TINY.to_dict()))
        before = torch.get_num_threads()
        try:
            assert speed.main(["--quick", "--configs", str(net_json), "--threads", "1", "--out", str(tmp_path)]) == 0
        finally:
            torch.set_num_threads(before)
        res = json.loads((tmp_path / "speed.json").read_text())
        assert {"config", "machine", "hardware", "nets", "smoother", "scaling", "optimisations"} <= set(res)
        assert res["config"]["quick"] is True and res["config"]["compile"] is False
        for peak in ("matmul", "matmul_bf16", "conv3x3"):
            assert res["hardware"][peak]["gflops"] > 0
        stages = res["nets"][str(net_json)]["stages"]
        assert set(stages) == set(speed.STAGES)
        for s in stages.values():
            assert s["min_ms"] > 0 and s["min_ms"] <= s["median_ms"] and s["gflop"] >= 0
        assert stages["generator"]["gflop"] > 0 and stages["correlation"]["gflop"] > 0  # FFT estimate
        assert {"predict", "update"} <= set(res["nets"][str(net_json)]["estimators"]["filter"]["500"])
        sc = res["scaling"]
        assert [r["headings"] for r in sc["heading_range"]] == [23, 45]
        assert [r["particles"] for r in sc["particles"]] == [500, 2000]
        assert [r["image_size"] for r in sc["image_size"]] == [48, 64]
        assert {
            "inference_mode",
            "no_grad",
            "channels_last",
            "bfloat16_autocast",
            "batch_4",
            "headings_one_by_one",
        } <= set(res["optimisations"])
        assert res["optimisations"]["inference_mode"]["speedup"] == pytest.approx(1.0)
        sm = res["smoother"]
        for name in ("pipeline", "plain"):
            assert {"isam2_add_frame", "batch_lm_per_frame_ms"} <= set(sm[name])
        assert sm["pipeline_lag"]["config"]["fixed_lag_s"] == 10.0 and "isam2_add_frame" in sm["pipeline_lag"]
        assert sm["pipeline"]["config"]["gnss_bias"] is not None and sm["plain"]["config"]["gnss_bias"] is None
        assert "# Speed" in (tmp_path / "speed.md").read_text()
        assert "run" not in res  # --quick leaves the whole run out

    def test_the_whole_run_is_timed_in_a_process_of_its_own(self, tmp_path, monkeypatch) -> None:
        monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
        cfg = speed.parse_args(["--quick", "--run", "--run-drive", "urban:3:300", "--run-frames", "4"])
        assert cfg.run and cfg.run_frames == 4
        run = speed.end_to_end(cfg)
        assert run["frames"] == 4 and run["prefetch"] is True and run["wall_clock_s"] > 0
        assert {key for key, _ in speed.RUN_STAGES} == set(run["ms_per_frame"])
        assert all(v >= 0 for v in run["ms_per_frame"].values()) and run["peak_rss_mb"] > 0
        assert "## The whole run" in "\n".join(speed.run_markdown(run))
        failed = speed.end_to_end(speed.parse_args(["--quick", "--run", "--run-drive", "nowhere:1"]))
        assert "failed with status 2" in failed["error"]

    def test_onnx_runtime_matches_torch_or_says_why_not(self) -> None:
        import speed_onnx

        torch.manual_seed(0)
        timer = lambda fn: {"min_ms": 1.0, "median_ms": 1.0} if fn() is not None else None  # noqa: E731
        rows = speed_onnx.onnx_runtime_rows(RSLNet(TINY), timer, threads=1)
        try:
            import onnxruntime  # noqa: F401
        except ImportError:
            assert "not installed" in rows["error"]
            return
        assert set(rows) == {"rotation_scoring", "generator", "embed_a", "embed_b", "sum"}
        for name in ("rotation_scoring", "generator", "embed_a", "embed_b"):
            assert rows[name]["max_abs_diff"] < 1e-4 and rows[name]["speedup"] == pytest.approx(1.0)
        assert "ONNX Runtime" in "\n".join(speed.onnx_markdown(rows, "tiny"))

    def test_scaled_config_keeps_geometry_consistent(self) -> None:
        from rslpf.net.config import get_config

        cpu = get_config("cpu")
        big = speed.scaled_config(cpu, size_factor=1.5)
        assert big.image_size == 192 and big.rotation.input_size == 144
        assert big.search_radius_px == 96 and big.resolution == cpu.resolution
        wide = speed.scaled_config(cpu, range_factor=4.0)
        assert wide.num_headings == 181 and wide.image_size == cpu.image_size


class TestHeadingSearch:
    def test_every_strategy_scores_the_same_pair(self) -> None:
        torch.manual_seed(0)
        net = RSLNet(TINY).eval()
        g = torch.Generator().manual_seed(2)
        n = TINY.image_size
        item = dict(
            radar=torch.rand(1, n, n, generator=g),
            satellite=torch.rand(3, n, n, generator=g),
            prior_heading=torch.tensor(0.3),
            true_heading=torch.tensor(0.32),
            offset=torch.tensor([3.0, -2.0]),
        )
        rows = heading_search.pair_scores(net, item, (2, 3), spacing=3)
        k = TINY.num_headings
        assert set(rows) == {
            "h (paper)",
            "h argmax, exact pass",
            "h argmax + embedding volume",
            "h top-2 re-scored",
            "h top-2 re-scored + embedding volume",
            "h top-3 re-scored",
            "h top-3 re-scored + embedding volume",
            "orientation histogram (heading only)",
            "orientation, exact pass",
            "orientation + embedding volume",
            "orientation top-2 re-scored",
            "orientation top-2 re-scored + embedding volume",
            "orientation top-3 re-scored",
            "orientation top-3 re-scored + embedding volume",
            f"all {k} headings",
        }
        for name, (e_theta, e_xy) in rows.items():
            assert 0 <= e_theta <= np.degrees(TINY.heading_range_rad) + 2.0, name
            if name.endswith("(heading only)"):
                assert np.isnan(e_xy)  # no pass, no position
            else:
                assert 0 <= e_xy <= np.hypot(3.0, 2.0) + 2 * TINY.correlation.search_radius_m, name


class TestFixedLag:
    def test_rows_and_main(self, tmp_path: Path, capsys) -> None:
        assert fixed_lag.main(["--frames", "80", "--lags", "3", "100", "--json", str(tmp_path / "lag.json")]) == 0
        res = json.loads((tmp_path / "lag.json").read_text())
        assert [r["lag_s"] for r in res["lags"]] == [3.0, 100.0]
        short, whole = res["lags"]
        assert whole["fixed_lag"] == pytest.approx(res["batch"], abs=0.05)  # a lag longer than the drive
        assert np.isfinite([short["fixed_lag"], short["online"]]).all() and short["ms_per_frame"] > 0
        assert "batch, whole drive" in capsys.readouterr().out


class TestPriorBox:
    def test_rows_and_main(self, tmp_path: Path, capsys) -> None:
        out = tmp_path / "box.json"
        argv = ["--worlds", "urban:3:300", "--maps", "osm", "--frames", "2", "--every", "5"]
        argv += ["--priors-per-frame", "2", "--sigmas", "0", "2", "--crops", "3", "--crop-spacings", "4"]
        assert prior_box.main([*argv, "--rules", "product", "--json", str(out)]) == 0
        res = json.loads(out.read_text())
        (row,) = res["rows"]
        crops = ["3 crops 4 m product", "3 crops 4 m product, box sigma=0"]
        assert row["trials"] == 4 and list(row["e_xy_mean"]) == ["mode", "box sigma=0", "box sigma=2", *crops]
        assert all(0 <= v < 100 for v in row["e_xy_mean"].values())
        assert res["summary"]["osm"] == row["e_xy_mean"] and "mean of 1" in capsys.readouterr().out


class TestCannyCheck:
    def test_geometry_keeps_the_papers_extent(self) -> None:
        assert canny_cv_check.size_for(0.8665) == 256 and canny_cv_check.size_for(1.3) == 170

    def test_run_registers_the_landmark_drive(self) -> None:
        """Landmark world, prior 6 m and 5 degrees off: the matcher at either working resolution
        brings the pose back to within a few metres."""
        from rslpf.baselines.canny_cv import CannyCVConfig

        drive = three_frame_drive()
        frames = np.array([0, 2])
        priors = drive.poses[frames] + np.array([6.0, -4.0, np.radians(5.0)])
        for res in canny_cv_check.RESOLUTIONS:
            est = canny_cv_check.run(drive, frames, priors, CannyCVConfig(), res)
            err = np.hypot(*(est[:, :2] - drive.poses[frames, :2]).T)
            assert est.shape == (2, 3) and np.all(err < 3.0), (res, err)


class TestFilterReplay:
    def test_variants_replayed_on_recorded_measurements(self, tmp_path, monkeypatch) -> None:
        import filter_replay

        monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
        out = tmp_path / "replay.json"
        args = ["--worlds", "urban:3:300", "--seeds", "1", "--smoother", "--json", str(out)]
        assert filter_replay.main([*args, "--variant", "map_shift_sigma=3,motion_variance_scale=1"]) == 0
        res = json.loads(out.read_text())
        same, other = res["rows"]
        assert same["settings"] == {} and other["settings"] == {"map_shift_sigma": 3.0, "motion_variance_scale": 1.0}
        for row in res["rows"]:
            for method in ("particle_filter", "smoother"):
                e = row[method]["per_world"]["urban:3:300"]
                assert 0 < e < 5.0 and row[method]["urban"] == row[method]["all"] == e
        recorded = list((tmp_path / "cache" / "replay").glob("urban_3_300_*.npz"))
        assert len(recorded) == 1
        # the settings as they are replay what the recording filter did, with its seed
        from rslpf.data.drives import load_drive
        from rslpf.estimators.filter import run_filter

        name, measurements = filter_replay.load_measurements(recorded[0])
        drive = load_drive(name)
        again = run_filter(drive, measurements, filter_replay.configs({})[0], seed=0)
        assert np.isfinite(again.estimates).all() and sum(m is not None for m in measurements) > 0.9 * len(drive)

    def test_smoother_settings_leave_the_filter_as_it_is(self) -> None:
        import filter_replay

        pf0, sm0 = filter_replay.configs({})
        text = (
            "smoother_likelihood_exponent=0.5,smoother_motion_variance_scale=2,smoother_max_modes=3,"
            "smoother_gnss_bias_tau=100,smoother_map_shift_sigma=4,smoother_gnss_sigma_scale=3"
        )
        pf, sm = filter_replay.configs(filter_replay.variant(text))
        assert pf == pf0 and sm != sm0
        assert (sm.likelihood_exponent, sm.max_modes, sm.gnss_sigma_scale) == (0.5, 3, 3.0)
        assert sm.motion.alpha1 == pytest.approx(2 * sm0.motion.alpha1)
        assert sm.gnss_bias.tau_s == 100.0 and sm.gnss_bias.sigma_m == sm0.gnss_bias.sigma_m
        assert sm.map_alignment.shift_sigma_m == 4.0 and pf.map_alignment == pf0.map_alignment

    def test_bad_variants_are_one_line(self) -> None:
        import filter_replay

        assert filter_replay.variant("") == {}
        assert filter_replay.variant("n_particles=500, map_exponent=0.1") == {"n_particles": 500, "map_exponent": 0.1}
        for bad in ("particles=5", "n_particles=", "n_particles=many"):
            with pytest.raises(ConfigError):
                filter_replay.variant(bad)


class TestSimSpeed:
    def test_variants_against_the_simulator_as_it_is(self, tmp_path, monkeypatch) -> None:
        import os

        import sim_speed

        monkeypatch.setenv("RSLPF_CACHE", str(tmp_path / "cache"))
        affinity = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
        out = tmp_path / "sim_speed.json"
        args = ["--drive", "urban:3:300", "--first", "2", "--frames", "2", "--step", "2"]
        assert sim_speed.main([*args, "--variant", "range_step_bins=3", "--rounds", "2", "--json", str(out)]) == 0
        res = json.loads(out.read_text())
        assert list(res["rows"]) == ["as it is", "range_step_bins=3"] and res["frames"] == [2, 4]
        same, coarse = res["rows"]["as it is"], res["rows"]["range_step_bins=3"]
        assert res["rounds"] == 2 and len(same["ms_median_by_round"]) == len(coarse["ms_median_by_round"]) == 2
        assert same["time_against_as_it_is"] == pytest.approx(1.0) and coarse["time_against_as_it_is"] > 0
        assert same["time_against_as_it_is_by_round"] == pytest.approx([1.0, 1.0])
        assert coarse["time_against_as_it_is_median_of_rounds"] > 0 and same["scans_timed"] >= 2
        assert same["mean_power_correlation"] == pytest.approx(1.0) and same["passes"] is True
        assert all(v == pytest.approx(1.0) for v in same["structure_ratios"].values())
        assert all(v == 0.0 for v in same["speckle_differences"].values())
        assert set(coarse["speckle_differences"]) == set(sim_speed.SPECKLE)
        assert 0.5 < coarse["mean_power_correlation"] < 1.0 and coarse["ms_median"] > 0
        if affinity is not None:
            assert os.sched_getaffinity(0) == affinity  # the one-core pin is undone
        assert sim_speed.main(["--drive", "urban:3:300", "--first", "290", "--json", str(out)]) == 2


class TestStreetMapErrors:
    def test_the_street_against_its_map_and_degraded_copies(self, shared_data: Path, tmp_path: Path, capsys) -> None:
        import street_map_errors

        out = tmp_path / "street.json"
        args = ["--drive", str(shared_data / "oxford_radar_tiny"), "--map", str(shared_data / "osm" / "oxford.osm")]
        assert street_map_errors.main([*args, "--priors-per-frame", "1", "--map-seeds", "1", "--json", str(out)]) == 0
        res = json.loads(out.read_text())
        rows = {r["variant"]: r for r in res["variants"]}
        assert list(rows) == [name for name, _ in street_map_errors.VARIANTS] and res["trials"] == 11
        assert rows["the map itself"]["runs"][0]["map_seed"] is None and len(rows["shifts x2"]["runs"]) == 1
        # the simulated street against its own map is easy; four times the simulator's shifts cost metres
        assert rows["the map itself"]["e_xy_mean"] < 1.0 < rows["shifts x4 (footprints ~4 m off)"]["e_xy_mean"]
        assert "| the map itself |" in capsys.readouterr().out
