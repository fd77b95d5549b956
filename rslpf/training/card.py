"""The model card of shipped RSL-Net weights, written from their metadata (``rslpf.export``,
``rslpf.calibrate --store``)."""

from __future__ import annotations

from ..net.rescore import HeadingMode
from .trainer import STAGE_MODULES

__all__ = ["model_card"]


def model_card(meta: dict) -> str:
    """Markdown model card from the weights' metadata."""
    hist = meta["history"]
    last = {h["stage"]: h for h in hist}
    lines = [
        f"# {meta['name']}",
        "",
        "RSL-Net (rotation selector h, generator g, U-Net embeddings e_A/e_B, FFT correlation p) in the",
        f"`{meta['net_config']['name']}` configuration: {meta['net_config']['image_size']} px at "
        f"{meta['net_config']['resolution']} m/px, heading search +-22.5 deg at 1 deg, (x, y) search "
        f"+-{meta['net_config']['correlation']['search_radius_m']:.1f} m. {meta['parameters']:,} parameters, "
        "stored in half precision.",
        "",
        f"Its map input: {_map_input(meta['net_config'])}.",
        "",
        f"**Trained on simulated data only** (rslpf's simulated worlds rendered as {_map_words(meta)} and",
        f"as Navtech radar, simulator version {meta['sim_version']}). It has never seen a real radar scan or",
        "a real map; expect a domain gap on real data.",
        "",
        "## How it was made",
        "",
        "```",
        *meta["commands"],
        "```",
        "",
        f"- training worlds: {', '.join(meta['train_bank']['drives'])} ({meta['train_bank']['samples']} pairs)",
        f"- validation worlds: {', '.join(meta['val_bank']['drives'])} ({meta['val_bank']['samples']} pairs)",
        "- stages (steps, minutes): " + ", ".join(_stage_budget(s, last[s], meta["train_config"]) for s in last),
        f"- machine: {meta['machine']}",
        *_training_choices(meta["train_config"]),
        *(f"- {note}" for note in meta.get("notes", [])),
        "",
        "## Validation (held-out worlds, full heading grid, argmax)",
        "",
        "| after stage | e_theta mean (deg) | e_xy mean (m) | e_xy median (m) |",
        "|---|---|---|---|",
        *(
            f"| {s} | {h['val_e_theta_mean_deg']:.2f} | {h['val_e_xy_mean']:.2f} | {h['val_e_xy_median']:.2f} |"
            for s, h in last.items()
        ),
        "",
        *_heading_modes(meta),
    ]
    return "\n".join(lines)


def _map_input(net: dict) -> str:
    """The weights' map input in words."""
    if net.get("map_kind", "imagery") == "osm":
        return "an OpenStreetMap raster with the channels " + ", ".join(f"`{c}`" for c in net.get("map_channels", ()))
    return f"overhead imagery ({net.get('satellite_channels', 3)} bands)"


def _map_words(meta: dict) -> str:
    kind = meta["net_config"].get("map_kind", "imagery")
    return "OpenStreetMap maps (with OSM's errors, rslpf.sim.osm_map)" if kind == "osm" else "satellite imagery"


def _heading_modes(meta: dict) -> list[str]:
    """Per heading mode: validation errors of the argmax estimates, temperatures, coverage."""
    reports = meta.get("calibration_reports") or {"argmax": meta["calibration_report"]}
    default = HeadingMode.parse(meta.get("heading_mode", meta.get("heading_candidates", 0)))
    lines = [
        "## Heading modes (validation worlds)",
        "",
        f"Default: `{default.key}`, {default.describe()} (`SensorModel.pretrained(heading_mode=...)` picks another).",
        "",
        "| heading mode | e_theta mean / median (deg) | e_xy mean / median (m) | T_xy | T_theta |",
        "|---|---|---|---|---|",
    ]
    for k, r in reports.items():
        errs = (
            (
                f"{r['e_theta_mean_deg']:.2f} / {r['e_theta_median_deg']:.2f} | {r['e_xy_mean']:.2f} / "
                f"{r['e_xy_median']:.2f}"
            )
            if "e_xy_mean" in r
            else "- | -"
        )
        temps = f"{r['temperature_xy']:.3f} | {r['temperature_theta']:.3f}"
        lines.append(f"| `{HeadingMode.parse(k).key}` | {errs} | {temps} |")
    lines += [
        "",
        "Share of validation pairs whose truth lies in the highest-density region, before and after the temperatures:",
        "",
        "| heading mode | | 68% region | 95% region |",
        "|---|---|---|---|",
    ]
    for k, r in reports.items():
        for key, what in (("xy", "x, y"), ("theta", "heading")):
            for when in ("before", "after"):
                c = r[f"{key}_{when}"]
                lines.append(f"| `{HeadingMode.parse(k).key}` | {what} {when} | {c['in_68']:.2f} | {c['in_95']:.2f} |")
    lines.append("")
    return lines


def _stage_budget(stage: str, last: dict, train: dict) -> str:
    """A stage's steps and minutes, or where its modules came from when it ran no step."""
    taken = set(STAGE_MODULES[stage]) <= set(train.get("init_modules") or ())
    if last["step"] == 0 and taken and train.get("init_from"):
        return f"{stage}: taken from {train['init_from']}"
    return f"{stage}: {last['step']} steps, {last['time_s'] / 60:.1f} min"


def _training_choices(train: dict) -> list[str]:
    """Where the run departs from the paper's plain recipe, in words."""
    lines = [
        f"- headings per training sample: {train.get('train_headings', 11)} of the grid (the true one, "
        "its near neighbours and random others)"
    ]
    nll = train.get("rotation_nll_weight", 0.0)
    if nll:
        lines.append(f"- rotation stage: the paper's L1 loss plus {nll} x -log alpha at the true heading")
    scale = train.get("pretrained_lr_scale", 1.0)
    if scale == 0:
        lines.append(
            "- end to end: h and g frozen after their pre-training; e_A, e_B and the temperature "
            "learn from the translation L1 loss alone"
        )
    elif scale != 1:
        lines.append(f"- end to end: h and g at {scale} x the learning rate of e_A and e_B")
    if train.get("lr_schedule", "constant") == "cosine":
        share = train.get("warmup_share", 0.05)
        lines.append(
            f"- learning rate {train.get('lr')} per stage: a linear warm-up over {share:.0%} of its steps, "
            "then a half cosine to 0"
        )
    return lines
