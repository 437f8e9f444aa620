"""White furnace: a white object inside a uniform white environment must look exactly as bright as the
environment, whatever its roughness, when energy is neither created nor lost."""

import numpy as np
import pytest

from renderer.brdf import integrate_dfg
from renderer.camera import Camera
from renderer.environment import uniform_environment
from renderer.material import Material, PanelLook
from renderer.primitives import make_uv_sphere
from renderer.render_settings import linear_measurement_settings

ROUGHNESS = [0.05, 0.25, 0.5, 0.75, 1.0]
# Documented tolerance: split-sum with Fdez-Aguera multiple scattering is exact for a uniform environment;
# what remains is the half-float environment, the 128x128 LUT's interpolation and 512-sample integration.
TOLERANCE = 0.02


def _sphere_pixels(renderer, material, multiple_scattering=True, centre=False):
    renderer.set_garment(make_uv_sphere(0.5))
    renderer.set_look_all(PanelLook(material))
    renderer.set_environment(uniform_environment(1.0))
    cam = Camera(np.array([0.0, 0.0, 2.5]), np.zeros(3), np.array([0.0, 1.0, 0.0]), yfov_deg=30)
    img = renderer.render_image(cam, linear_measurement_settings(background="color", background_color=(-1, -1, -1),
                                                                  multiple_scattering=multiple_scattering))
    import cv2

    # Inside the silhouette only: multisampled edge pixels mix in the background.
    on_sphere = cv2.erode((img[..., 0] > -0.5).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert on_sphere.mean() > 0.2
    return img[on_sphere] if not centre else img[118:138, 118:138]


@pytest.mark.parametrize("metallic", [0.0, 1.0])
@pytest.mark.parametrize("roughness", ROUGHNESS)
def test_white_furnace(renderer, roughness, metallic):
    white = Material.solid("white", (1.0, 1.0, 1.0), roughness=roughness, metallic=metallic)
    px = _sphere_pixels(renderer, white)
    assert abs(px.mean() - 1.0) < TOLERANCE, f"mean radiance {px.mean():.4f}"
    assert np.percentile(np.abs(px - 1.0), 99) < 2 * TOLERANCE


def test_single_scattering_loses_the_energy_the_lut_predicts(renderer):
    """With energy compensation off, a rough white metal loses energy; the loss equals 1 - (A + B)."""
    metal = Material.solid("metal", (1.0, 1.0, 1.0), roughness=1.0, metallic=1.0)
    px = _sphere_pixels(renderer, metal, multiple_scattering=False)
    assert px.mean() < 0.7
    # At the sphere's centre NoV ~ 1: expected radiance is A + B of the integral at (1, 1), about 0.31.
    a, b = integrate_dfg(1.0, 1.0)
    centre = _sphere_pixels(renderer, metal, multiple_scattering=False, centre=True)
    assert abs(centre.mean() - (a + b)) < 0.03, (centre.mean(), a + b)


def test_brdf_lut_matches_numpy_mirror(renderer):
    lut = renderer.ibl.read_brdf_lut()
    n = lut.shape[0]
    for nov, rough in [(0.1, 0.2), (0.5, 0.5), (0.9, 0.1), (0.3, 0.9), (0.99, 0.99)]:
        i, j = int(rough * n), int(nov * n)
        a, b = integrate_dfg((j + 0.5) / n, (i + 0.5) / n, samples=512)
        assert abs(lut[i, j, 0] - a) < 2e-3 and abs(lut[i, j, 1] - b) < 2e-3, (nov, rough, lut[i, j], (a, b))


def test_sh9_reproduces_uniform_and_linear_environments():
    from renderer.environment import environment_from_array, equirect_directions, eval_sh9_irradiance

    d, _ = equirect_directions(64, 128)
    # Radiance 1 + y (brighter sky): irradiance / pi = 1 + (2/3) y exactly (bands 0 and 1 only).
    env = environment_from_array(np.repeat((1.0 + d[..., 1:2]), 3, axis=2).astype(np.float32))
    for n in ([0, 1, 0], [0, -1, 0], [1, 0, 0]):
        e = eval_sh9_irradiance(env.sh_irradiance, np.array(n, float))
        assert np.allclose(e, 1.0 + 2.0 / 3.0 * n[1], atol=0.01), (n, e)


@pytest.mark.parametrize("sheen_roughness", [0.3, 0.7])
def test_white_furnace_with_sheen(renderer, sheen_roughness):
    """KHR_materials_sheen's albedo scaling: a white fabric with white sheen still reflects exactly the
    environment (the layers below lose what the sheen adds)."""
    white = Material.solid("white", (1.0, 1.0, 1.0), roughness=0.7)
    white.sheen_color, white.sheen_roughness = (1.0, 1.0, 1.0), sheen_roughness
    px = _sphere_pixels(renderer, white)
    assert abs(px.mean() - 1.0) < TOLERANCE, f"mean radiance {px.mean():.4f}"
    assert np.percentile(np.abs(px - 1.0), 99) < 3 * TOLERANCE


def test_sheen_lights_the_rim_of_a_dark_fabric(renderer):
    """Sheen is a grazing-angle lobe: on a dark fabric it brightens the silhouette far more than the centre."""
    def rim_and_centre(material):
        renderer.set_garment(make_uv_sphere(0.5))
        renderer.set_look_all(PanelLook(material))
        renderer.set_environment(uniform_environment(1.0))
        cam = Camera(np.array([0.0, 0.0, 2.5]), np.zeros(3), np.array([0.0, 1.0, 0.0]), yfov_deg=30)
        img = renderer.render_image(cam, linear_measurement_settings(background="color",
                                                                      background_color=(-1, -1, -1)))
        on = img[..., 0] > -0.5
        ys, xs = np.nonzero(on)
        cy, cx = ys.mean(), xs.mean()
        r = np.hypot(ys - cy, xs - cx)
        lum = img[ys, xs].mean(axis=1)
        return lum[r > 0.85 * r.max()].mean(), lum[r < 0.3 * r.max()].mean()
    plain = Material.solid("navy", (0.05, 0.05, 0.12), roughness=0.8)
    velvet = Material.solid("navy", (0.05, 0.05, 0.12), roughness=0.8)
    velvet.sheen_color, velvet.sheen_roughness = (0.5, 0.5, 0.6), 0.4
    rim0, centre0 = rim_and_centre(plain)
    rim1, centre1 = rim_and_centre(velvet)
    assert rim1 - rim0 > 3 * max(centre1 - centre0, 0.0) and rim1 - rim0 > 0.05, (rim0, rim1, centre0, centre1)


def test_sheen_albedo_table():
    """The sheen lobe's directional albedo: in [0, 1], larger at grazing views and for rougher sheen, and
    the quadrature converged (32 against 128 samples)."""
    from renderer.brdf import sheen_albedo_lut, sheen_directional_albedo
    lut = sheen_albedo_lut(16)
    assert lut.min() >= 0.0 and lut.max() <= 1.0
    assert sheen_directional_albedo(0.2, 0.6) > sheen_directional_albedo(0.9, 0.6)
    assert sheen_directional_albedo(0.9, 0.9) > sheen_directional_albedo(0.9, 0.3)
    for nov, r in [(0.3, 0.4), (0.7, 0.8), (0.95, 0.5)]:
        assert abs(sheen_directional_albedo(nov, r, 32) - sheen_directional_albedo(nov, r, 128)) < 0.01


def test_solid_background_is_the_colour_through_the_display_transform(renderer):
    """A solid background is a clear with the colour the background shader gives it: exposure and sRGB
    encoding apply as they do to the garment, and changing the colour or exposure changes the clear."""
    from common.image_io import linear_to_srgb
    from renderer.render_settings import RenderSettings

    renderer.set_garment(make_uv_sphere(0.1))
    cam = Camera(np.array([0.0, 0.0, 2.5]), np.zeros(3), np.array([0.0, 1.0, 0.0]), yfov_deg=30)
    for colour, exposure in (((0.2, 0.05, 0.6), 0.0), ((0.2, 0.05, 0.6), 1.5), ((0.9, 0.4, 0.0), -1.0)):
        linear = renderer.render_image(cam, linear_measurement_settings(background_color=colour, exposure=exposure))
        np.testing.assert_allclose(linear[0, 0], np.array(colour) * 2.0 ** exposure, atol=2e-3)
        encoded = renderer.render_image(cam, RenderSettings(tone_mapper="none", background="color",
                                                            background_color=colour, exposure=exposure))
        np.testing.assert_allclose(encoded[0, 0], linear_to_srgb(np.clip(np.array(colour) * 2.0 ** exposure, 0, 1)),
                                   atol=2e-3)
        assert np.allclose(encoded[:4, :4], encoded[0, 0], atol=1e-6)      # every background pixel, not one


def test_white_balance_scales_every_channel_of_the_view(renderer):
    """The camera's white balance is a linear gain per channel on everything the view shows: the garment, an
    environment background and a solid one."""
    renderer.set_garment(make_uv_sphere(0.3))
    renderer.set_look_all(PanelLook(Material("grey", np.full((4, 4, 3), 0.5, np.float32))))
    cam = Camera(np.array([0.0, 0.0, 2.5]), np.zeros(3), np.array([0.0, 1.0, 0.0]), yfov_deg=30)
    gains = np.array([1.6, 1.0, 0.55])
    for background in ("blurred", "color"):
        scene = dict(background=background, background_color=(0.2, 0.3, 0.4))
        neutral = renderer.render_image(cam, linear_measurement_settings(**scene))
        balanced = renderer.render_image(cam, linear_measurement_settings(**scene, white_balance=tuple(gains)))
        h, w = neutral.shape[:2]
        for y, x in ((h // 2, w // 2), (2, 2)):                       # the garment, the background
            assert neutral[y, x].min() > 0.05, (background, y, x, neutral[y, x])
            np.testing.assert_allclose(balanced[y, x], neutral[y, x] * gains, rtol=2e-3, atol=1e-4)
    with pytest.raises(ValueError, match="white_balance"):
        linear_measurement_settings(white_balance=(1.0, -1.0, 1.0))
