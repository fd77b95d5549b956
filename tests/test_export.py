"""rslpf.export: the model card reads the weights' metadata, one or several heading modes."""

from __future__ import annotations

from rslpf.export import model_card


def _report(e_theta: float, t_theta: float) -> dict:
    region = {"in_68": 0.7, "in_95": 0.95}
    return dict(
        samples=400,
        e_theta_mean_deg=e_theta,
        e_theta_median_deg=e_theta / 2,
        e_xy_mean=4.0,
        e_xy_median=2.5,
        temperature_xy=1.5,
        temperature_theta=t_theta,
        xy_before=region,
        xy_after=region,
        theta_before=region,
        theta_after=region,
    )


def _meta(**kw) -> dict:
    net = {"name": "cpu", "image_size": 128, "resolution": 1.3, "correlation": {"search_radius_m": 83.2}}
    history = [
        {
            "stage": "end_to_end",
            "step": 10,
            "time_s": 60.0,
            "val_e_theta_mean_deg": 4.5,
            "val_e_xy_mean": 6.4,
            "val_e_xy_median": 3.3,
        }
    ]
    return dict(
        name="rslnet_cpu",
        net_config=net,
        parameters=1000,
        sim_version="1.0.0",
        commands=["python -m x"],
        train_bank={"drives": ["urban:1000:1500"], "samples": 9},
        val_bank={"drives": ["urban:2000"], "samples": 3},
        history=history,
        machine="2-core CPU",
        train_config={},
        **kw,
    )


class TestModelCard:
    def test_one_row_per_heading_mode_and_the_default_named(self) -> None:
        reports = {"top3+volume": _report(0.70, 3.0), "top3": _report(2.18, 4.08), "argmax": _report(4.52, 4.38)}
        card = model_card(_meta(heading_mode="top3+volume", calibration_reports=reports))
        assert "**Trained on simulated data only**" in card
        assert "Default: `top3+volume`, h's 3 best headings re-scored + embedding volume" in card
        assert "| `top3+volume` | 0.70 / 0.35 | 4.00 / 2.50 | 1.500 | 3.000 |" in card
        assert "| `top3` | 2.18 / 1.09 | 4.00 / 2.50 | 1.500 | 4.080 |" in card
        assert "| `argmax` | 4.52 / 2.26 | 4.00 / 2.50 | 1.500 | 4.380 |" in card

    def test_weights_with_numbered_heading_modes(self) -> None:
        reports = {"3": _report(2.18, 4.08), "0": _report(4.52, 4.38)}
        card = model_card(_meta(heading_candidates=3, calibration_reports=reports))
        assert "Default: `top3`, h's 3 best headings re-scored" in card
        assert "| `top3` | 2.18 / 1.09 |" in card and "| `argmax` | 4.52 / 2.26 |" in card

    def test_weights_from_before_heading_modes(self) -> None:
        legacy = _report(4.52, 4.38)
        for key in ("e_theta_mean_deg", "e_theta_median_deg", "e_xy_mean", "e_xy_median"):
            legacy.pop(key)
        card = model_card(_meta(calibration_report=legacy))
        assert "Default: `argmax`, argmax alpha (paper)" in card
        assert "| `argmax` | - | - | 1.500 | 4.380 |" in card
