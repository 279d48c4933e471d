"""The HIL-like domains' mechanisms: each moves its statistic the documented way, the
synthetic (training) domain keeps none of them, and the parameters behave physically."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from paidvit.synth import (
    CAD_MATERIALS,
    MOCKUP_MATERIALS,
    OpticsEffects,
    SensorEffects,
    TangoRenderer,
    UniformPoseSampler,
    sample_domain,
)
from paidvit.synth.mechanisms import MECHANISMS, mechanism
from paidvit.synth.optics import defocus_radius_px, disc_kernel
from paidvit.synth.sensor import response_lut

SIZE = (480, 300)
"""Large enough for a defocus disc of about a pixel."""
IMAGES = 5


DEFOCUS_SIZE = (1280, 800)
"""Defocus is a pixel or so at 1920×1200 (the camera is focused near the close end)."""


@pytest.mark.parametrize("mech", MECHANISMS, ids=lambda m: m.name)
def test_each_mechanism_moves_its_statistic_the_documented_way(mech):
    renderer = TangoRenderer(DEFOCUS_SIZE if mech.name == "defocus" else SIZE, domain=mech.domain)
    changes = []
    for seed in range(IMAGES):
        R, t = UniformPoseSampler().sample(np.random.default_rng(seed), renderer.camera)
        sample = sample_domain(mech.domain, np.random.default_rng(100 + seed))
        on = renderer.render_with(R, t, sample, np.random.default_rng(200 + seed))
        off = renderer.render_with(R, t, mech.without(sample), np.random.default_rng(200 + seed))
        np.testing.assert_array_equal(on.mask, off.mask)  # the target does not move
        changes.append(mech.direction * (mech.statistic(on) - mech.statistic(off)))
    assert np.mean(changes) > 0, f"{mech.name}: {mech.statistic_name} moved {changes}"
    assert min(changes) > -0.05 * max(changes), f"{mech.name}: against its direction {changes}"


def test_the_synthetic_domain_keeps_its_cad_materials_ideal_lens_and_sensor():
    for seed in range(20):
        sample = sample_domain("synthetic", np.random.default_rng(seed))
        assert sample.materials is CAD_MATERIALS
        assert sample.optics == OpticsEffects() and sample.sensor == SensorEffects()
        assert sample.lighting.environment is None and sample.lighting.beam is None


def test_hil_domains_photograph_the_mockup():
    for domain in ("lightbox", "sunlamp"):
        sample = sample_domain(domain, np.random.default_rng(0))
        assert sample.materials is MOCKUP_MATERIALS and sample.lighting.environment is not None
    assert MOCKUP_MATERIALS.is_mockup and not CAD_MATERIALS.is_mockup


def test_sunlamp_lamp_never_in_view_and_sometimes_flaring():
    off_axis = []
    for seed in range(400):
        d = sample_domain("sunlamp", np.random.default_rng(seed)).lighting.key_dir
        off_axis.append(np.degrees(np.arccos(np.clip(d[2], -1, 1))))
    off_axis = np.array(off_axis)
    assert off_axis.min() >= 24.0  # outside the 20.5° half-diagonal field of view
    assert 0.1 < np.mean(off_axis <= 40.0) < 0.3  # against the lamp in about a fifth


def test_lamp_hot_spot_dims_the_beam_but_shadows_nothing():
    from paidvit.synth.domains import BEAM_FALLOFF
    from paidvit.synth.mechanisms import shadowed_fraction

    hot_spot = mechanism("lamp hot spot")
    renderer = TangoRenderer(SIZE, domain="sunlamp")
    for seed in range(3):
        R, t = UniformPoseSampler().sample(np.random.default_rng(seed), renderer.camera)
        sample = sample_domain("sunlamp", np.random.default_rng(300 + seed))
        assert BEAM_FALLOFF[0] <= sample.lighting.beam.falloff < BEAM_FALLOFF[1] < 1.0
        on = renderer.render_with(R, t, sample, np.random.default_rng(seed))
        off = renderer.render_with(R, t, hot_spot.without(sample), np.random.default_rng(seed))
        # the core's edge keeps ≥ 10 % of the axis's irradiance: what was lit stays lit
        assert shadowed_fraction(on) - shadowed_fraction(off) < 0.01


def test_lightbox_environment_carries_the_light_boxes_irradiance():
    from paidvit.synth.domains import cap_solid_angle

    light = sample_domain("lightbox", np.random.default_rng(3)).lighting
    env = light.environment
    irradiance = env.lobe_radiance * cap_solid_angle(env.lobe_radius_deg)
    np.testing.assert_allclose(irradiance[1:], light.fill_intensity, rtol=1e-12)
    assert irradiance[0] == pytest.approx(light.key_intensity)


def test_defocus_follows_the_thin_lens_law():
    optics = OpticsEffects(aperture_m=0.01, focus_m=5.0)
    assert defocus_radius_px(optics, 5.0, 1000.0) == 0.0
    near, far = defocus_radius_px(optics, 2.5, 1000.0), defocus_radius_px(optics, 10.0, 1000.0)
    assert near == pytest.approx(0.5 * 0.01 * 1000 * (1 / 2.5 - 1 / 5))
    assert far == pytest.approx(0.5 * 0.01 * 1000 * (1 / 5 - 1 / 10))
    assert defocus_radius_px(replace(optics, aperture_m=0.0), 2.5, 1000.0) == 0.0
    kernel = disc_kernel(2.3)
    assert kernel.sum() == pytest.approx(1.0) and kernel.shape == (7, 7)
    assert kernel[3, 3] == kernel.max() and kernel[0, 0] == 0.0


def test_response_curve_is_monotonic_full_range_and_brightens():
    for gamma in (1.0, 1.4, 2.0):
        lut = response_lut(gamma).astype(int)
        assert lut[0] == 0 and lut[255] == 255 and np.all(np.diff(lut) >= 0)
    assert np.all(response_lut(1.8)[1:255] >= response_lut(1.2)[1:255])
    np.testing.assert_array_equal(response_lut(1.0), np.arange(256))


def test_unknown_mechanism_names_the_known_ones():
    with pytest.raises(KeyError, match="lens flare"):
        mechanism("moonlight")
