"""Bad input gets a clear error or a handled result: never a crash, a hang or a traceback from deep inside."""

import time

import numpy as np
import pytest

from renderer.camera import orbit_camera
from renderer.environment import EnvironmentFileError, environment_from_array, load_environment
from renderer.garment import GarmentError, load_garment
from common.image_io import ImageReadError, read_image, write_image
from renderer.material import Material, PanelLook
from renderer.render_settings import RenderSettings

from conftest import TEST_DATA


def _write_obj(path, vertices, faces, uvs=None):
    lines = [f"v {x} {y} {z}" for x, y, z in vertices]
    if uvs is not None:
        lines += [f"vt {u} {v}" for u, v in uvs]
        lines += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in faces]
    else:
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def _grid(n):
    s = np.linspace(0, 1, n)
    u, v = np.meshgrid(s, s)
    verts = np.stack([u.ravel() * 0.5, v.ravel() * 0.7, np.zeros(n * n)], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return verts, faces, np.stack([u.ravel(), v.ravel()], 1)


def test_empty_mesh(tmp_path):
    p = tmp_path / "empty.obj"
    p.write_text("# nothing here\n")
    with pytest.raises(GarmentError, match="no triangles"):
        load_garment(p)


def test_mesh_with_nans_drops_bad_triangles_or_refuses(tmp_path):
    verts, faces, uvs = _grid(10)
    verts[5] = np.nan
    g = load_garment(_write_obj(tmp_path / "some_nan.obj", verts, faces, uvs))
    assert np.isfinite(g.positions).all() and len(g.faces) < len(faces)
    verts[:] = np.nan
    with pytest.raises(GarmentError, match="non-finite"):
        load_garment(_write_obj(tmp_path / "all_nan.obj", verts, faces, uvs))


def test_mesh_without_uvs_is_unwrapped(tmp_path, renderer):
    verts, faces, _ = _grid(20)
    g = load_garment(_write_obj(tmp_path / "no_uv.obj", verts, faces))
    assert g.unwrapped and np.isfinite(g.uvs).all()
    assert abs(sum(p.area_m2 for p in g.panels) - 0.35) < 1e-3
    renderer.set_garment(g)
    img = renderer.render_image(orbit_camera(*g.bounds), RenderSettings())
    assert np.isfinite(img).all()


@pytest.mark.slow
def test_million_triangles_render_and_refuse_to_unwrap(tmp_path, renderer):
    verts, faces, uvs = _grid(709)                       # 1,000,000+ triangles
    assert len(faces) >= 1_000_000
    from renderer.garment import build_garment

    g = build_garment("big", verts, None, uvs, faces, np.zeros(len(faces), int), ["big"])
    renderer.set_garment(g)
    img = renderer.render_image(orbit_camera(*g.bounds), RenderSettings())
    assert img.std() > 0
    no_uv = _write_obj(tmp_path / "big_no_uv.obj", verts[:200_000], faces[(faces < 200_000).all(1)][:400_000])
    t = time.perf_counter()
    with pytest.raises(GarmentError, match="no UVs"):
        load_garment(no_uv, max_unwrap_faces=100_000)
    assert time.perf_counter() - t < 30


def test_unreadable_and_truncated_exr(tmp_path):
    garbage = tmp_path / "garbage.exr"
    garbage.write_bytes(b"this is not an image" * 100)
    with pytest.raises(EnvironmentFileError, match="garbage.exr"):
        load_environment(garbage)
    good = TEST_DATA / "hdri/apartment.exr"
    data = good.read_bytes()
    truncated = tmp_path / "truncated.exr"
    truncated.write_bytes(data[: len(data) // 3])
    with pytest.raises(EnvironmentFileError, match="truncated.exr"):
        load_environment(truncated)
    with pytest.raises(EnvironmentFileError, match="no such file"):
        load_environment(tmp_path / "missing.hdr")


def test_one_pixel_images(renderer, tmp_path):
    env = environment_from_array(np.full((1, 1, 3), 0.7, np.float32))
    renderer.set_environment(env)
    renderer.set_look_all(PanelLook(Material("one", np.full((1, 1, 3), 0.3, np.float32))))
    from renderer.primitives import make_plane

    renderer.set_garment(make_plane(1.0), PanelLook(Material("one", np.full((1, 1, 3), 0.3, np.float32))))
    img = renderer.render_image(orbit_camera(*renderer.garment.bounds, elevation_deg=45), RenderSettings())
    assert np.isfinite(img).all()
    write_image(tmp_path / "one.png", np.ones((1, 1, 3)))
    assert read_image(tmp_path / "one.png").shape == (1, 1, 3)


@pytest.mark.slow
def test_huge_images_are_downsampled_not_refused(renderer):
    big = np.zeros((8192, 16384, 3), np.float32)
    big[:4096] = 2.0                                       # bright sky, dark ground
    env = environment_from_array(big)
    assert env.radiance.shape[1] <= 2048
    t = time.perf_counter()
    renderer.set_environment(env)
    albedo = np.zeros((8192, 16384, 3), np.uint8)
    renderer.set_look_all(PanelLook(Material("huge", albedo)))
    from renderer.primitives import make_plane

    renderer.set_garment(make_plane(1.0), PanelLook(Material("huge", albedo)))
    img = renderer.render_image(orbit_camera(*renderer.garment.bounds), RenderSettings())
    assert np.isfinite(img).all() and time.perf_counter() - t < 60


def test_image_reader_messages(tmp_path):
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    with pytest.raises(ImageReadError, match="empty"):
        read_image(empty)
    with pytest.raises(ImageReadError, match="folder"):
        read_image(tmp_path)


def test_atomic_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out.png"
    with pytest.raises(ValueError):
        write_image(target, np.zeros((0, 5, 3)))
    assert list(tmp_path.iterdir()) == []
    write_image(target, np.ones((4, 4, 3)))
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]
