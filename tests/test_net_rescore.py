"""rslpf.net.rescore and RSLNet's heading re-scoring (h proposes, the correlation decides)."""

from __future__ import annotations

import pytest
import torch

from rslpf.errors import ConfigError
from rslpf.net.config import (
    CorrelationConfig,
    EmbeddingConfig,
    GeneratorConfig,
    NetConfig,
    RotationSelectorConfig,
)
from rslpf.net.correlation import correlation_volume
from rslpf.net.rescore import HeadingMode, heading_candidates, relative_headings, rescored_logits
from rslpf.net.rslnet import RSLNet
from rslpf.net.warp import warp_se2


def _net() -> RSLNet:
    torch.manual_seed(0)
    cfg = NetConfig(
        name="tiny",
        image_size=32,
        resolution=1.5,
        heading_range_rad=0.2,
        heading_step_rad=0.025,
        rotation=RotationSelectorConfig(input_size=16, base_channels=4, max_channels=8, num_res_blocks=1),
        generator=GeneratorConfig(base_channels=4, max_channels=8, num_res_blocks=1, stem_kernel=3),
        embedding=EmbeddingConfig(base_channels=4, max_channels=8, num_levels=3),
        correlation=CorrelationConfig(search_radius_m=12.0, temperature=0.1),
    )
    return RSLNet(cfg).eval()


def _inputs(b: int = 3) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(1)
    return torch.rand(b, 1, 32, 32, generator=g), torch.rand(b, 3, 32, 32, generator=g), torch.rand(b, generator=g)


class TestHeadingCandidates:
    def test_non_maximum_suppression(self) -> None:
        logits = torch.tensor([[0.0, 5.0, 4.9, 4.8, 1.0, 3.0, 0.5, 2.0]])
        # 0, 2 and 3 lie within 3 steps of 1; 5 is next and suppresses 4, 6, 7; then the best not taken
        assert heading_candidates(logits, 3, spacing=3).tolist() == [[1, 5, 2]]
        assert heading_candidates(logits, 2, spacing=2).tolist() == [[1, 3]]
        assert heading_candidates(logits, 3, spacing=1).tolist() == [[1, 2, 3]]

    def test_falls_back_to_best_untaken_when_suppression_leaves_none(self) -> None:
        logits = torch.tensor([[1.0, 2.0, 3.0, 4.0, 5.0], [5.0, 4.0, 3.0, 2.0, 1.0]])
        assert heading_candidates(logits, 3, spacing=5).tolist() == [[4, 3, 2], [0, 1, 2]]

    def test_rejects_impossible_requests(self) -> None:
        with pytest.raises(ConfigError):
            heading_candidates(torch.zeros(2, 4), 5)
        with pytest.raises(ConfigError):
            heading_candidates(torch.zeros(4), 2)


class TestRescoredLogits:
    def test_candidates_take_their_evidence_and_neighbours_keep_h_shape(self) -> None:
        logits = torch.tensor([[0.0, 1.0, 3.0, 2.5, 0.5, 0.2, 1.5, 0.1, -1.0]])
        cand = heading_candidates(logits, 2, spacing=2)
        assert cand.tolist() == [[2, 6]]
        out = rescored_logits(logits, cand, torch.tensor([[10.0, 12.0]]), spacing=2)
        assert float(out[0, 2]) == 10.0 and float(out[0, 6]) == 12.0
        # 1 and 3 lie in 2's window, 5 and 7 in 6's; 0, 4 and 8 refer to h's best (2)
        for j, ref, ev in ((1, 2, 10.0), (3, 2, 10.0), (5, 6, 12.0), (7, 6, 12.0), (0, 2, 10.0), (8, 2, 10.0)):
            assert float(out[0, j]) == pytest.approx(ev + float(logits[0, j] - logits[0, ref])), j
        assert int(out.argmax()) == 6

    def test_argmax_is_always_the_best_candidate(self) -> None:
        g = torch.Generator().manual_seed(0)
        logits = torch.randn(200, 45, generator=g) * 3
        cand = heading_candidates(logits, 3, spacing=3)
        evidence = torch.randn(200, 3, generator=g)
        out = rescored_logits(logits, cand, evidence, spacing=3)
        assert torch.equal(out.argmax(1), cand.gather(1, evidence.argmax(1, keepdim=True)).squeeze(1))


class TestRescoredForward:
    def test_chosen_candidate_equals_a_single_heading_pass(self) -> None:
        net = _net()
        radar, sat, theta0 = _inputs()
        with torch.no_grad():
            out = net(radar, sat, theta0, heading_mode=HeadingMode(3, spacing=2))
            assert out.candidates.shape == (3, 3) and out.candidate_evidence.shape == (3, 3)
            best = out.candidate_evidence.argmax(1)
            chosen = out.candidates.gather(1, best[:, None]).squeeze(1)
            assert torch.equal(out.alpha.argmax(1), chosen)
            torch.testing.assert_close(out.alpha.sum(1), torch.ones(3))
            delta = out.deltas.gather(1, chosen[:, None])  # (B, 1): one heading, alpha = 1
            single = net(radar, sat, theta0, deltas=delta)
        torch.testing.assert_close(out.heading, single.heading)
        torch.testing.assert_close(out.rotated, single.rotated)
        torch.testing.assert_close(out.surface, single.surface, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(out.offset_soft, single.offset_soft, atol=1e-5, rtol=1e-5)

    def test_evidence_is_the_log_partition_of_each_candidate(self) -> None:
        net = _net()
        radar, sat, theta0 = _inputs(2)
        with torch.no_grad():
            out = net(radar, sat, theta0, heading_mode="top4")
            for c in range(4):
                delta = out.deltas.gather(1, out.candidates[:, c : c + 1])
                single = net(radar, sat, theta0, deltas=delta)
                logits = net.correlation.correlate(single.emb_a, single.emb_b) / net.correlation.temperature
                torch.testing.assert_close(
                    out.candidate_evidence[:, c], torch.logsumexp(logits.flatten(1), 1), atol=1e-4, rtol=1e-5
                )

    def test_off_by_default(self) -> None:
        net = _net()
        radar, sat, theta0 = _inputs(2)
        with torch.no_grad():
            out = net(radar, sat, theta0)
        assert out.candidates is None and out.candidate_evidence is None


class TestHeadingMode:
    def test_keys_round_trip(self) -> None:
        for key in ("argmax", "top3", "argmax+volume", "top3+volume"):
            assert HeadingMode.parse(key).key == key
        assert HeadingMode.parse("top3+volume") == HeadingMode(3, volume=True)
        assert HeadingMode.parse(3) == HeadingMode.parse("3") == HeadingMode(3)  # legacy heading_candidates
        assert HeadingMode.parse(0) == HeadingMode()
        assert HeadingMode(3, volume=True).passes == 3 and HeadingMode().passes == 1

    def test_rejects_bad_modes(self) -> None:
        for bad in ("top1", "top", "volume", "argmax+top3", 1):
            with pytest.raises(ConfigError):
                HeadingMode.parse(bad)
        with pytest.raises(ConfigError):
            HeadingMode(2, spacing=0)


class TestEmbeddingVolume:
    def test_alpha_is_the_softmax_of_each_headings_log_partition(self) -> None:
        net = _net()
        radar, sat, theta0 = _inputs()
        with torch.no_grad():
            base = net(radar, sat, theta0, heading_mode="top3")
            out = net(radar, sat, theta0, heading_mode="top3+volume")
            rel = relative_headings(base.headings, base.heading)
            logits = correlation_volume(net.correlation, base.emb_a, base.emb_b, rel)
        evidence = torch.logsumexp(logits.flatten(2), 2)
        torch.testing.assert_close(out.heading_evidence, evidence)
        torch.testing.assert_close(out.alpha, torch.softmax(evidence, 1))
        best = evidence.argmax(1)
        torch.testing.assert_close(out.heading, base.headings.gather(1, best[:, None]).squeeze(1))
        # the base pass's own heading is the zero turn of the volume
        zero = rel.abs().argmin(1)
        torch.testing.assert_close(rel.gather(1, zero[:, None]), torch.zeros(3, 1))
        base_logits = net.correlation.correlate(base.emb_a, base.emb_b) / net.correlation.temperature
        torch.testing.assert_close(logits[torch.arange(3), zero], base_logits, atol=1e-5, rtol=1e-5)

    def test_surface_is_the_chosen_slice_and_emb_b_is_turned_to_it(self) -> None:
        net = _net()
        radar, sat, theta0 = _inputs(2)
        with torch.no_grad():
            out = net(radar, sat, theta0, heading_mode="argmax+volume")
            again = net.correlation(out.emb_a, out.emb_b)
        torch.testing.assert_close(out.surface, again.surface, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(out.offset_argmax, again.offset_argmax)
        torch.testing.assert_close(out.surface.exp().flatten(1).sum(1), torch.ones(2))
        assert out.candidates is None and out.heading_evidence.shape == out.alpha.shape

    def test_volume_peaks_at_the_turn_that_undoes_a_rotation(self) -> None:
        """e_B = e_A turned clockwise by 6 grid steps: the heading of greatest log-partition
        is the counter-clockwise turn of 6 steps, whichever heading the pass had."""
        net = _net()
        emb_a = torch.nn.functional.avg_pool2d(
            torch.randn(1, 1, 32, 32, generator=torch.Generator().manual_seed(4)), 3, 1, 1
        )
        step = net.config.heading_step_rad
        emb_b = warp_se2(emb_a, torch.tensor([-6 * step]))
        turns = torch.arange(-8, 9, dtype=torch.float32)[None] * step
        logits = correlation_volume(net.correlation, emb_a, emb_b, turns)
        assert int(torch.logsumexp(logits.flatten(2), 2).argmax()) == 8 + 6
