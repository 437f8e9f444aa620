"""GLB and texture-set export: files parsed back, the viewer's mapping reproduced, failures leave nothing."""

import json
import math
import os
import struct

import cv2
import numpy as np
import pytest

from app.export import texture_set as ex_set
from app.export import ExportError, export_glb, export_texture_set
from common import atomic_files
from renderer.garment import build_garment
from common.image_io import read_image, srgb_to_linear
from renderer.material import Material, PanelLook, PrintDecal, TilingTransform

from conftest import checker

# --------------------------------------------------------------------------------------------------------
# helpers


def quad_garment():
    """Two flat vertical panels facing +Z with v up the garment (grain 0): 'left' is 50 cm wide on 0.4 UV
    (125 cm per UV unit), 'right' 30 cm on 0.4 UV (75 cm per UV unit); side by side in [0, 1]^2."""
    positions, uvs, faces = [], [], []
    for i, (x0, size, u0) in enumerate([(0.0, 0.5, 0.05), (0.6, 0.3, 0.55)]):
        positions += [(x0, 0, 0), (x0 + size, 0, 0), (x0 + size, size, 0), (x0, size, 0)]
        uvs += [(u0, 0.05), (u0 + 0.4, 0.05), (u0 + 0.4, 0.45), (u0, 0.45)]
        faces += [(4 * i, 4 * i + 1, 4 * i + 2), (4 * i, 4 * i + 2, 4 * i + 3)]
    return build_garment("quad", np.array(positions, float), None, np.array(uvs, float), np.array(faces),
                         np.array([0, 0, 1, 1]), ["left", "right"])


def tilted_garment(theta_deg=20.0, cm_per_uv=60.0):
    """One panel whose UV axes are turned by theta against the garment's vertical: grain = theta."""
    g = np.linspace(0.1, 0.9, 4)
    u, v = np.meshgrid(g, g)
    uv = np.column_stack([u.ravel(), v.ravel()])
    t = math.radians(theta_deg)
    d = (uv - 0.1) * cm_per_uv / 100.0
    pos = np.column_stack([math.cos(t) * d[:, 0] - math.sin(t) * d[:, 1],
                           math.sin(t) * d[:, 0] + math.cos(t) * d[:, 1], np.zeros(len(d))])
    idx = np.arange(16).reshape(4, 4)
    a, b, c, e = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, e], -1).reshape(-1, 3)])
    return build_garment("tilted", pos, None, uv, faces, np.zeros(len(faces), int), ["panel"])


def checker_material(normal=None, normal_scale=1.0):
    return Material("checker", checker(64, 2), normal=normal, normal_scale=normal_scale)


def tilted_normal(n=(0.6, 0.0, 0.8)):
    return np.full((8, 8, 3), np.asarray(n) * 0.5 + 0.5, np.float32)


def read_glb(path):
    data = open(path, "rb").read()
    magic, version, total = struct.unpack_from("<III", data, 0)
    assert (magic, version, total) == (0x46546C67, 2, len(data))
    json_len, json_type = struct.unpack_from("<II", data, 12)
    assert json_type == 0x4E4F534A and json_len % 4 == 0
    doc = json.loads(data[20:20 + json_len])
    bin_len, bin_type = struct.unpack_from("<II", data, 20 + json_len)
    assert bin_type == 0x004E4942 and 28 + json_len + bin_len == len(data)
    blob = data[28 + json_len:]
    assert doc["asset"]["version"] == "2.0" and doc["buffers"][0]["byteLength"] <= bin_len
    return doc, blob


def accessor(doc, blob, index):
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    dtype = {5126: np.float32, 5125: np.uint32}[acc["componentType"]]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[acc["type"]]
    a = np.frombuffer(blob, dtype, acc["count"] * width, view["byteOffset"] + acc.get("byteOffset", 0))
    return a.reshape(acc["count"], width) if width > 1 else a


def texture_image(doc, blob, texture_index):
    image = doc["images"][doc["textures"][texture_index]["source"]]
    assert image["mimeType"] == "image/png"
    view = doc["bufferViews"][image["bufferView"]]
    png = blob[view["byteOffset"]:view["byteOffset"] + view["byteLength"]]
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    return img[:, :, ::-1].astype(np.float32) / 255.0 if img.ndim == 3 else img.astype(np.float32) / 255.0


def shader_tile(uv, panel, tiling):
    """pbr.glsl tileCoordinates(panelCm()), written out again here."""
    cm = (uv - panel.uv_min) * panel.cm_per_uv - np.asarray(tiling.offset_cm)
    a = math.radians(tiling.rotation_deg + panel.grain_deg)
    c, s = math.cos(a), math.sin(a)
    return np.column_stack([c * cm[:, 0] - s * cm[:, 1], s * cm[:, 0] + c * cm[:, 1]]) / \
        np.array([tiling.tile_width_cm, tiling.tile_height_cm])


def khr_apply(khr, st):
    """KHR_texture_transform as the sample model, Babylon.js, three.js and Blender apply it."""
    r, (sx, sy), (ox, oy) = khr.get("rotation", 0.0), khr.get("scale", [1, 1]), khr.get("offset", [0, 0])
    x, y = st[:, 0] * sx, st[:, 1] * sy
    return np.column_stack([math.cos(r) * x + math.sin(r) * y + ox, -math.sin(r) * x + math.cos(r) * y + oy])


def no_leftovers(folder):
    return [p.name for p in folder.iterdir() if p.name.startswith(".")]


# --------------------------------------------------------------------------------------------------------
# GLB: structure


def test_glb_structure_parses_and_trimesh_loads(tmp_path):
    import trimesh

    garment = quad_garment()
    assert [round(p.cm_per_uv, 6) for p in garment.panels] == [125.0, 75.0]
    assert all(abs(p.grain_deg) < 1e-6 for p in garment.panels)
    path = tmp_path / "quad.glb"
    report = export_glb(path, garment, [PanelLook(checker_material(tilted_normal()))] * 2, mode="transform")
    assert report.mode == "transform" and report.panels == 2 and report.bytes == path.stat().st_size
    doc, blob = read_glb(path)
    assert "KHR_texture_transform" in doc["extensionsUsed"]
    prims = doc["meshes"][0]["primitives"]
    assert len(doc["meshes"]) == 1 and len(prims) == 2 and len(doc["materials"]) == 2
    for panel, prim in zip(garment.panels, prims):
        attr = prim["attributes"]
        pos_acc = doc["accessors"][attr["POSITION"]]
        assert pos_acc["count"] == 4 and pos_acc["type"] == "VEC3"
        pos = accessor(doc, blob, attr["POSITION"])
        sel = garment.positions[np.unique(garment.faces[panel.face_start:panel.face_start + panel.face_count])]
        np.testing.assert_allclose(pos_acc["min"], sel.min(axis=0))
        np.testing.assert_allclose(pos_acc["max"], sel.max(axis=0))
        np.testing.assert_allclose(pos.min(axis=0), pos_acc["min"])
        assert doc["accessors"][attr["TANGENT"]]["type"] == "VEC4"
        assert np.allclose(np.linalg.norm(accessor(doc, blob, attr["NORMAL"]), axis=1), 1.0, atol=1e-6)
        uv = accessor(doc, blob, attr["TEXCOORD_0"])
        np.testing.assert_allclose(np.sort(uv[:, 1]), np.sort(1.0 - garment.uvs[sel_idx(garment, panel), 1]), atol=1e-6)
        assert accessor(doc, blob, prim["indices"]).size == 6
        mat = doc["materials"][prim["material"]]
        pbr = mat["pbrMetallicRoughness"]
        assert {"baseColorTexture", "metallicRoughnessTexture"} <= set(pbr) and "normalTexture" in mat
        assert mat["name"] == panel.name and mat["doubleSided"] is True
    assert all(s["wrapS"] == s["wrapT"] == 10497 for s in doc["samplers"])
    mr = texture_image(doc, blob, doc["materials"][0]["pbrMetallicRoughness"]["metallicRoughnessTexture"]["index"])
    assert abs(mr[..., 1].mean() - Material("x", np.zeros((1, 1, 3))).default_roughness) < 2 / 255   # G = roughness
    assert mr[..., 2].max() == 0.0                                                                    # B = metallic
    for process in (False, True):
        scene = trimesh.load(path, process=process)
        assert sum(len(g.vertices) for g in scene.geometry.values()) == len(garment.positions)


def sel_idx(garment, panel):
    return np.unique(garment.faces[panel.face_start:panel.face_start + panel.face_count])


# --------------------------------------------------------------------------------------------------------
# GLB: transform mode


@pytest.mark.parametrize("tiling", [TilingTransform(7.0, 7.0, rotation_deg=15.0, offset_cm=(1.5, -2.0)),
                                    TilingTransform(9.0, 4.0, rotation_deg=70.0, offset_cm=(0.5, 3.0)),  # 70 + 20 = 90
                                    TilingTransform(6.0, 3.0, rotation_deg=-20.0)])                      # 0 degrees
def test_khr_transform_reproduces_the_shader_mapping(tmp_path, tiling):
    garment = tilted_garment(20.0)
    panel = garment.panels[0]
    assert abs(panel.grain_deg - 20.0) < 1e-6
    path = tmp_path / "t.glb"
    export_glb(path, garment, [PanelLook(checker_material(), tiling)], mode="transform")
    doc, blob = read_glb(path)
    prim = doc["meshes"][0]["primitives"][0]
    info = doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]
    khr = info["extensions"]["KHR_texture_transform"]
    assert khr["texCoord"] == 0 and info["texCoord"] == 1
    st = accessor(doc, blob, prim["attributes"]["TEXCOORD_0"]).astype(np.float64)
    uv = np.column_stack([st[:, 0], 1.0 - st[:, 1]])
    t = shader_tile(uv, panel, tiling)
    expected = np.column_stack([t[:, 0], 1.0 - t[:, 1]])     # glTF samples top-left first: t.y flips
    np.testing.assert_allclose(khr_apply(khr, st), expected, atol=1e-5)
    # the fallback texcoords for viewers without the extension hold the same coordinates
    np.testing.assert_allclose(accessor(doc, blob, prim["attributes"]["TEXCOORD_1"]), expected, atol=1e-4)


def test_tile_size_changes_the_khr_scale(tmp_path):
    garment = quad_garment()
    scales = []
    for cm in (10.0, 5.0):
        path = tmp_path / f"{cm}.glb"
        export_glb(path, garment, [PanelLook(checker_material(), TilingTransform(cm, cm))] * 2, mode="transform")
        doc, _ = read_glb(path)
        scales.append(doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]
                      ["extensions"]["KHR_texture_transform"]["scale"])
    np.testing.assert_allclose(scales[0], [12.5, 12.5])       # 125 cm per UV unit / 10 cm tiles
    np.testing.assert_allclose(scales[1], [25.0, 25.0])


def test_transform_mode_turns_normal_texels_with_the_tile(tmp_path):
    path = tmp_path / "n.glb"
    look = PanelLook(checker_material(tilted_normal(), normal_scale=0.7), TilingTransform(10, 10, rotation_deg=90))
    report = export_glb(path, quad_garment(), [look] * 2, mode="transform")
    doc, blob = read_glb(path)
    normal_info = doc["materials"][0]["normalTexture"]
    assert normal_info["scale"] == pytest.approx(0.7)
    n = texture_image(doc, blob, normal_info["index"]) * 2 - 1
    # sampleFabric: n.xy = rotate2(n.xy, (cos, -sin)): +x of the tile is -v of the panel at 90 degrees
    np.testing.assert_allclose(n.reshape(-1, 3).mean(axis=0), [0.0, -0.6, 0.8], atol=0.01)
    assert any("turned" in w for w in report.warnings)


def test_transform_mode_refuses_prints_and_sheared_tiles(tmp_path):
    garment = quad_garment()
    decal = PrintDecal(np.ones((4, 4, 4)), center_cm=(10, 10), size_cm=(5, 5))
    path = tmp_path / "p.glb"
    with pytest.raises(ExportError, match=r"(?s)'left' has 1 print.*mode='baked'"):
        export_glb(path, garment, [PanelLook(checker_material(), prints=[decal]), PanelLook(checker_material())],
                   mode="transform")
    with pytest.raises(ExportError, match=r"(?s)sheared.*mode='baked'"):
        export_glb(path, garment, [PanelLook(checker_material(), TilingTransform(10, 5, rotation_deg=30))] * 2,
                   mode="transform")
    assert not path.exists() and not no_leftovers(tmp_path)


def test_auto_mode_picks_transform_or_baked(tmp_path):
    garment = quad_garment()
    plain = export_glb(tmp_path / "a.glb", garment, [PanelLook(checker_material())], bake_size=64)
    assert plain.mode == "transform" and not plain.warnings
    decal = PrintDecal(np.ones((4, 4, 4)), center_cm=(10, 10), size_cm=(5, 5))
    printed = export_glb(tmp_path / "b.glb", garment, [PanelLook(checker_material(), prints=[decal])] * 2,
                         bake_size=64)
    assert printed.mode == "baked" and any("print" in w for w in printed.warnings)
    doc, _ = read_glb(tmp_path / "b.glb")
    assert "extensionsUsed" not in doc and all(s["wrapS"] == 33071 for s in doc["samplers"])


# --------------------------------------------------------------------------------------------------------
# GLB: baked mode


@pytest.fixture(scope="module")
def baked_quad(tmp_path_factory):
    """The quad with a 10 cm checker, and on 'left' a print (top half red, bottom half blue) at (20, 15) cm."""
    rgba = np.zeros((16, 16, 4), np.float32)
    rgba[:8] = (1, 0, 0, 1)
    rgba[8:] = (0, 0, 1, 1)
    decal = PrintDecal(rgba, center_cm=(20.0, 15.0), size_cm=(8.0, 8.0), roughness=0.2)
    material = Material("checker", checker(64, 2), roughness=np.full((4, 4), 0.9))
    looks = [PanelLook(material, TilingTransform(10, 10), [decal]), PanelLook(material, TilingTransform(10, 10))]
    path = tmp_path_factory.mktemp("baked") / "quad.glb"
    report = export_glb(path, quad_garment(), looks, mode="baked", bake_size=512)
    doc, blob = read_glb(path)
    return report, doc, blob


def _crossings(profile):
    """Positions (fractional pixels) where a 0-1 profile crosses 0.5."""
    s = profile - 0.5
    i = np.nonzero(np.sign(s[:-1]) != np.sign(s[1:]))[0]
    return i + s[i] / (s[i] - s[i + 1])


def test_baked_checker_has_the_metric_period(baked_quad):
    report, doc, blob = baked_quad
    assert report.mode == "baked" and not report.warnings
    pbr = doc["materials"][0]["pbrMetallicRoughness"]
    albedo = texture_image(doc, blob, pbr["baseColorTexture"]["index"])[..., 0]
    n = albedo.shape[0]
    assert albedo.shape == (512, 512)
    # the garment's UVs are used as they are: pixel column x holds u = (x + 0.5) / n, row y holds v = 1 - (y + 0.5) / n
    for u0, cm_per_uv, row in ((0.05, 125.0, 353), (0.55, 75.0, 300)):    # rows clear of the print
        x0, x1 = int(u0 * n) + 3, int((u0 + 0.4) * n) - 3
        xs = _crossings(albedo[row, x0:x1]) + x0
        square_px = 5.0 / cm_per_uv * n                           # 5 cm squares (checker of 2 x 2 per 10 cm tile)
        assert len(xs) >= 4
        assert abs(np.mean(np.diff(xs)) - square_px) / square_px < 0.01
        # phase: edges at multiples of 5 cm from the panel's UV origin, pixel centres at (x + 0.5) / n
        expected = (u0 + 5.0 * np.arange(1, 30) / cm_per_uv) * n - 0.5
        assert np.abs(xs[:, None] - expected[None, :]).min(axis=1).max() < 0.75
        # and vertically (v up: row = (1 - v) n - 0.5)
        col = int((u0 + 0.35) * n)
        ys = _crossings(albedo[int(0.55 * n) + 3:int(0.95 * n) - 3, col]) + int(0.55 * n) + 3
        assert abs(np.mean(np.diff(ys)) - square_px) / square_px < 0.01
        expected_y = (1.0 - (0.05 + 5.0 * np.arange(1, 30) / cm_per_uv)) * n - 0.5
        assert np.abs(ys[:, None] - expected_y[None, :]).min(axis=1).max() < 0.75


def test_baked_print_lands_where_center_cm_says(baked_quad):
    _, doc, blob = baked_quad
    mat = doc["materials"][0]
    albedo = texture_image(doc, blob, mat["pbrMetallicRoughness"]["baseColorTexture"]["index"])
    mr = texture_image(doc, blob, mat["pbrMetallicRoughness"]["metallicRoughnessTexture"]["index"])
    n = albedo.shape[0]

    def texel(cm_x, cm_y):
        u, v = 0.05 + cm_x / 125.0, 0.05 + cm_y / 125.0
        return int(round((1 - v) * n - 0.5)), int(round(u * n - 0.5))

    red, blue = albedo[texel(20, 17)], albedo[texel(20, 13)]        # print's top half is +y on the panel
    np.testing.assert_allclose(red, [1, 0, 0], atol=0.02)
    np.testing.assert_allclose(blue, [0, 0, 1], atol=0.02)
    assert mr[texel(20, 17)][1] == pytest.approx(0.2, abs=0.01)      # the print's roughness
    assert mr[texel(34, 15)][1] == pytest.approx(0.9, abs=0.01)      # the fabric's beside it
    outside = albedo[texel(27.5, 17.5)]                              # right of the print: a checker square
    assert np.allclose(outside, outside[0]) and outside[0] in (0.0, 1.0)
    row = albedo[texel(20, 17)[0], :, 0] - albedo[texel(20, 17)[0], :, 2]   # red minus blue
    ink = np.nonzero(row > 0.5)[0]
    assert abs((ink.max() - ink.min() + 1) - 8.0 / 125.0 * n) <= 2.0  # 8 cm wide


def test_baked_normals_turn_with_the_tile(tmp_path):
    path = tmp_path / "n.glb"
    look = PanelLook(checker_material(tilted_normal(), normal_scale=1.0), TilingTransform(10, 10, rotation_deg=90))
    export_glb(path, quad_garment(), [look] * 2, mode="baked", bake_size=128)
    doc, blob = read_glb(path)
    info = doc["materials"][0]["normalTexture"]
    assert info["scale"] == 1.0
    n = texture_image(doc, blob, info["index"]) * 2 - 1
    inside = n[int(0.6 * 128):int(0.9 * 128), int(0.1 * 128):int(0.4 * 128)].reshape(-1, 3)
    np.testing.assert_allclose(inside.mean(axis=0), [0.0, -0.6, 0.8], atol=0.01)


def test_bundled_tee_bakes(tmp_path):
    import trimesh
    from renderer.assets import DEFAULT_GARMENT
    from renderer.garment import load_garment

    tee = load_garment(DEFAULT_GARMENT)
    path = tmp_path / "tee.glb"
    report = export_glb(path, tee, [PanelLook(checker_material(tilted_normal()), TilingTransform(8, 8))],
                        mode="baked", bake_size=512)
    assert any("overlap" in w for w in report.warnings)           # the pattern's panels share UV space
    doc, blob = read_glb(path)
    assert len(doc["meshes"][0]["primitives"]) == len(tee.panels) == len(doc["materials"])
    total = 0
    for prim in doc["meshes"][0]["primitives"]:
        uv = accessor(doc, blob, prim["attributes"]["TEXCOORD_0"])
        assert uv.min() >= 0.0 and uv.max() <= 1.0
        total += doc["accessors"][prim["attributes"]["POSITION"]]["count"]
    assert total == len(tee.positions)
    scene = trimesh.load(path, process=False)
    assert sum(len(g.vertices) for g in scene.geometry.values()) == len(tee.positions)


# --------------------------------------------------------------------------------------------------------
# GLB: failures


def test_glb_write_failures_leave_nothing(tmp_path, monkeypatch):
    garment, looks = quad_garment(), [PanelLook(checker_material())]
    with pytest.raises(ExportError, match="does not exist"):
        export_glb(tmp_path / "missing" / "x.glb", garment, looks)
    assert not (tmp_path / "missing").exists()
    (tmp_path / "dir.glb").mkdir()
    with pytest.raises(ExportError, match="is a folder"):
        export_glb(tmp_path / "dir.glb", garment, looks)
    target = tmp_path / "keep.glb"
    target.write_bytes(b"previous export")

    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic_files, "publish", fail)
    with pytest.raises(ExportError, match="No space left"):
        export_glb(target, garment, looks)
    assert target.read_bytes() == b"previous export"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.glb", "keep.glb"]


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="machine: root writes into read-only folders")
def test_glb_read_only_folder(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(ExportError, match="cannot write"):
            export_glb(folder / "x.glb", quad_garment(), [PanelLook(checker_material())])
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o755)


@pytest.mark.parametrize("kwargs,message", [
    ({"mode": "fast"}, "mode must be one of"),
    ({"normal_convention": "directx"}, "OpenGL"),
    ({"bake_size": 0}, "bake_size"),
    ({"looks": 3}, "3 looks for the 2 panels"),
    ({"path": "x.gltf"}, ".glb suffix"),
])
def test_glb_bad_arguments(tmp_path, kwargs, message):
    args = {"path": tmp_path / "x.glb", "garment": quad_garment(), "looks": [PanelLook(checker_material())]}
    args.update(kwargs)
    if isinstance(args["looks"], int):
        args["looks"] = [PanelLook(checker_material())] * args["looks"]
    if isinstance(args["path"], str):
        args["path"] = tmp_path / args["path"]
    with pytest.raises(ExportError, match=message):
        export_glb(**args)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------------------
# Texture sets


def set_material(**kw):
    h, w = 16, 24
    albedo = np.dstack([np.tile(np.linspace(0, 1, w), (h, 1))] * 3).astype(np.float32)
    return Material("fabric", albedo, normal=np.full((h, w, 3), [0.7, 0.6, 0.85], np.float32),
                    roughness=np.full((h, w), 0.3), metallic=np.full((h, w), 0.2), **kw)


@pytest.mark.parametrize("preset,names", [
    ("blender", ["F_BaseColor.png", "F_Normal.png", "F_Roughness.png", "F_Metallic.png"]),
    ("unreal", ["T_F_BC.png", "T_F_N.png", "T_F_ORM.png"]),
    ("unity", ["F_Albedo.png", "F_Normal.png", "F_MetallicSmoothness.png"]),
    ("unity_hdrp", ["F_BaseMap.png", "F_Normal.png", "F_MaskMap.png"]),
    ("gltf", ["F_baseColor.png", "F_normal.png", "F_occlusionRoughnessMetallic.png"]),
])
def test_texture_set_file_names(tmp_path, preset, names):
    report = export_texture_set(tmp_path / "set", "F", set_material(), preset=preset)
    folder = tmp_path / "set"
    assert sorted(p.name for p in folder.iterdir()) == sorted(names + ["F_material.json"])
    assert sorted(p.name for p in report.files) == sorted(names + ["F_material.json"])
    assert report.bytes == sum(p.stat().st_size for p in folder.iterdir())
    info = json.loads((folder / "F_material.json").read_text())
    assert info["preset"] == preset and info["source"] == "fabric"
    assert info["normal_convention"] == ("directx" if preset == "unreal" else "opengl")
    assert sorted(info["maps"].values()) == sorted(names)


def test_directx_normals_flip_green(tmp_path):
    m = set_material()
    export_texture_set(tmp_path / "gl", "F", m)
    export_texture_set(tmp_path / "dx", "F", m, normal_convention="directx")
    gl, dx = read_image(tmp_path / "gl" / "F_Normal.png"), read_image(tmp_path / "dx" / "F_Normal.png")
    np.testing.assert_allclose(dx[..., 1], 1.0 - gl[..., 1], atol=1.5 / 255)
    np.testing.assert_array_equal(dx[..., [0, 2]], gl[..., [0, 2]])
    n = np.array([0.4, 0.2, 0.7])
    np.testing.assert_allclose(gl[0, 0], n / np.linalg.norm(n) * 0.5 + 0.5, atol=1 / 255)   # renormalised
    export_texture_set(tmp_path / "ue", "F", m, preset="unreal")
    np.testing.assert_array_equal(read_image(tmp_path / "ue" / "T_F_N.png"), dx)
    # a DirectX source is converted, not copied
    export_texture_set(tmp_path / "src", "F", Material("dx", m.albedo, normal=dx, normal_convention="directx"))
    np.testing.assert_allclose(read_image(tmp_path / "src" / "F_Normal.png"), gl, atol=1.5 / 255)


def test_sixteen_bit_png_and_packed_channels(tmp_path):
    import OpenImageIO as oiio

    export_texture_set(tmp_path / "b", "F", set_material(), bits=16)
    raw = cv2.imread(str(tmp_path / "b" / "F_Roughness.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and abs(int(raw[0, 0]) - round(0.3 * 65535)) <= 1
    inp = oiio.ImageInput.open(str(tmp_path / "b" / "F_BaseColor.png"))
    assert str(inp.spec().format) == "uint16"
    inp.close()
    export_texture_set(tmp_path / "u", "F", set_material(), preset="unreal")
    orm = read_image(tmp_path / "u" / "T_F_ORM.png")
    np.testing.assert_allclose(orm[0, 0], [1.0, 0.3, 0.2], atol=1 / 255)
    export_texture_set(tmp_path / "y", "F", set_material(roughness_factor=0.5), preset="unity")
    ms = read_image(tmp_path / "y" / "F_MetallicSmoothness.png")
    assert ms.shape[2] == 4
    np.testing.assert_allclose(ms[0, 0], [0.2, 0.2, 0.2, 1.0 - 0.15], atol=1 / 255)   # factor applied
    shiny = Material("metal", np.ones((4, 4, 3)), roughness=np.full((4, 4), 0.7), metallic=np.full((4, 4), 0.8))
    export_texture_set(tmp_path / "z", "F", shiny, preset="unity")
    raw = cv2.imread(str(tmp_path / "z" / "F_MetallicSmoothness.png"), cv2.IMREAD_UNCHANGED)   # BGRA
    np.testing.assert_allclose(raw[0, 0] / 255.0, [0.8, 0.8, 0.8, 0.3], atol=1 / 255)   # straight, not clipped to A


def test_exr_is_float_and_linear(tmp_path):
    m = set_material()
    export_texture_set(tmp_path / "e", "F", m, fmt="exr")
    color = read_image(tmp_path / "e" / "F_BaseColor.exr")
    np.testing.assert_allclose(color, srgb_to_linear(m.albedo), atol=2e-3)
    assert read_image(tmp_path / "e" / "F_Roughness.exr")[0, 0, 0] == pytest.approx(0.3, abs=1e-3)
    info = json.loads((tmp_path / "e" / "F_material.json").read_text())
    assert info["color_space"]["base_color"] == "linear"


def test_missing_maps_get_defaults(tmp_path):
    m = Material("plain", np.full((8, 12, 3), 0.5, np.float32))
    export_texture_set(tmp_path, "P", m, tile_size_cm=(8, 6))
    n = read_image(tmp_path / "P_Normal.png")
    assert n.shape == (8, 12, 3)
    np.testing.assert_allclose(n[0, 0], [0.5, 0.5, 1.0], atol=1 / 255)
    assert read_image(tmp_path / "P_Roughness.png")[3, 5, 0] == pytest.approx(m.default_roughness, abs=1 / 255)
    assert read_image(tmp_path / "P_Metallic.png").max() == 0.0
    assert json.loads((tmp_path / "P_material.json").read_text())["tile_size_cm"] == [8.0, 6.0]


def test_texture_sets_at_a_power_of_two_size_still_tile(tmp_path):
    """size=1024: every map 1024², resampled with wrap-around filtering (a tile of 128x132 px stays a tile:
    its wrap seam is about as large as its interior steps), normals unit length, the JSON saying the size and
    the source pixels behind it."""
    from inference.tileability import wrap_seam_ratio
    rng = np.random.default_rng(2)
    h, w = 132, 128
    yy, xx = np.mgrid[0:h, 0:w]
    pattern = 0.5 + 0.3 * np.sin(2 * np.pi * xx / w * 3) * np.cos(2 * np.pi * yy / h * 2)
    albedo = np.dstack([pattern, pattern * 0.8, 0.3 + 0 * pattern]).astype(np.float32)
    tilt = 0.3 * np.sin(2 * np.pi * xx / w * 5)
    normal = np.dstack([tilt, 0 * tilt, np.ones_like(tilt)])
    normal = (normal / np.linalg.norm(normal, axis=2, keepdims=True) * 0.5 + 0.5).astype(np.float32)
    m = Material("t", albedo, normal=normal, roughness=np.clip(pattern, 0, 1), metallic=np.zeros((h, w)))
    export_texture_set(tmp_path, "F", m, size=1024)
    info = json.loads((tmp_path / "F_material.json").read_text())
    assert info["size_px"] == [1024, 1024] and info["source_px"] == [128, 132]
    for name in ("F_BaseColor.png", "F_Normal.png", "F_Roughness.png"):
        img = read_image(tmp_path / name)
        assert img.shape[:2] == (1024, 1024)
        # a smooth tile magnified 8x has interior steps near 8-bit quantisation (1.13 here, measured); a resize
        # that does not wrap puts a seam of about 6 into it
        assert wrap_seam_ratio(img) < 1.25, name
    n = read_image(tmp_path / "F_Normal.png") * 2 - 1
    np.testing.assert_allclose(np.linalg.norm(n, axis=2), 1.0, atol=0.02)
    export_texture_set(tmp_path / "native", "F", m)
    assert json.loads((tmp_path / "native" / "F_material.json").read_text())["size_px"] == [128, 132]


@pytest.mark.parametrize("kwargs,message", [
    ({"preset": "maya"}, "preset must be one of"),
    ({"bits": 12}, "bits must be 8 or 16"),
    ({"fmt": "jpg"}, "fmt must be"),
    ({"name": "a/b"}, "no folders"),
    ({"name": ""}, "texture set name"),
    ({"normal_convention": "dx"}, "normal_convention"),
    ({"tile_size_cm": (0, 5)}, "tile_size_cm"),
    ({"size": 1000}, "size must be one of"),
    ({"size": True}, "size must be one of"),
])
def test_texture_set_bad_arguments(tmp_path, kwargs, message):
    args = {"name": "F", **kwargs}
    with pytest.raises(ExportError, match=message):
        export_texture_set(tmp_path / "out", material=set_material(), **args)
    assert not (tmp_path / "out").exists()


def test_texture_set_is_replaced_whole_or_not_at_all(tmp_path, monkeypatch):
    folder = tmp_path / "set"
    export_texture_set(folder, "F", set_material())
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    brighter = Material("new", np.ones((4, 4, 3)), roughness=np.full((4, 4), 0.9))
    real_write, calls = ex_set.write_image, []

    def failing_write(path, pixels, bits=8, **kw):
        calls.append(path)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return real_write(path, pixels, bits, **kw)

    monkeypatch.setattr(ex_set, "write_image", failing_write)
    with pytest.raises(ExportError, match="nothing was changed"):
        export_texture_set(folder, "F", brighter)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    monkeypatch.setattr(ex_set, "write_image", real_write)

    def failing_exchange(a, b):          # the one step that swaps the new folder in
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(atomic_files, "_exchange", failing_exchange)
    with pytest.raises(ExportError, match="Input/output error"):
        export_texture_set(folder, "F", brighter)
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before
    assert not no_leftovers(folder)


def test_failed_set_into_new_folder_removes_it(tmp_path, monkeypatch):
    monkeypatch.setattr(ex_set, "write_image", lambda *a, **k: (_ for _ in ()).throw(OSError(28, "disk full")))
    with pytest.raises(ExportError, match="disk full"):
        export_texture_set(tmp_path / "a" / "b", "F", set_material())
    assert list(tmp_path.iterdir()) == []


def test_export_command_writes_a_saved_projects_glb_and_texture_sets(tmp_path, capsys):
    """`fabricdiffusion export PROJECT --glb --texture-set`: no window; the GLB holds the garment with its
    material, the texture set is at the asked size and records the size the fabric is worn at."""
    from app.cli import main
    from app.document import Document
    from app.project_files import save_project
    from app.results import ResultStore, RunResult
    from inference.extraction import PBRMaps
    rng = np.random.default_rng(0)
    tex = rng.random((64, 64, 3)).astype(np.float32)
    maps = PBRMaps(tex, np.tile(np.float32([0.5, 0.5, 1.0]), (64, 64, 1)), np.full((64, 64), 0.6, np.float32),
                   np.zeros((64, 64), np.float32))
    doc, store = Document(), ResultStore()
    c = doc.new_capture("texture", [[0, 0], [10, 0], [10, 10], [0, 10]], False)
    c.run, c.status, c.scale_cm = 1, "done", [5.0, 5.0, 0.5]
    doc.next_run = 2
    store.put(1, RunResult("texture", [tex], pbr={0: maps}))
    doc.panel("front").material = c.id
    doc.panel("front").tiling.width_cm = doc.panel("front").tiling.height_cm = 6.5
    project = tmp_path / "project"
    save_project(project, doc, store)
    glb, sets = tmp_path / "tee.glb", tmp_path / "sets"
    assert main(["export", str(project), "--glb", str(glb), "--texture-set", str(sets), "--size", "512",
                 "--preset", "unreal"]) == 0
    blob = glb.read_bytes()
    magic, version, length = struct.unpack_from("<III", blob)
    assert magic == 0x46546C67 and version == 2 and length == len(blob)
    info = json.loads((sets / "Fabric_1_material.json").read_text())
    assert info["tile_size_cm"] == [6.5, 6.5] and info["size_px"] == [512, 512] and info["preset"] == "unreal"
    assert read_image(next(sets.glob("*_BC.png"))).shape[:2] == (512, 512)
    # a print capture comes out as a decal: RGBA and its size in cm
    from app.document import PrintPlacement
    rgba = np.zeros((40, 80, 4), np.float32)
    rgba[10:30, 20:60] = (0.9, 0.2, 0.1, 1.0)
    p = doc.new_capture("print", [[0, 0], [10, 0], [10, 10], [0, 10]], False)
    p.run, p.status = 2, "done"
    doc.next_run = 3
    store.put(2, RunResult("print", [rgba[..., :3]], prints={0: rgba}))
    doc.panel("front").prints.append(PrintPlacement(p.id, [20.0, 30.0], 18.0))
    save_project(project, doc, store)
    assert main(["export", str(project), "--texture-set", str(sets), "--capture", "Print 2"]) == 0
    decal = json.loads((sets / "Print_2_decal.json").read_text())
    assert decal["size_cm"] == [18.0, 9.0] and decal["alpha"] == "straight"
    back = read_image(sets / "Print_2_Decal.png")
    assert back.shape == (40, 80, 4) and back[20, 40, 3] == 1.0 and back[0, 0, 3] == 0.0
    assert (sets / "Fabric_1_material.json").is_file()                 # the fabric's set is still there
    assert main(["export", str(project)]) == 2
    assert "nothing to export" in capsys.readouterr().err
    assert main(["export", str(project), "--texture-set", str(sets), "--capture", "Fabric 9"]) == 2
    assert "no finished fabric or print capture named 'Fabric 9'" in capsys.readouterr().err


def test_a_height_map_goes_into_the_texture_set(tmp_path):
    """A material with a height map (the analytic estimator's) gets <name>_Height / T_<name>_H, linear grey."""
    m = set_material()
    m.height = np.tile(np.linspace(0.2, 0.8, m.albedo.shape[1], dtype=np.float32), (m.albedo.shape[0], 1))
    export_texture_set(tmp_path / "b", "F", m)
    h = read_image(tmp_path / "b" / "F_Height.png")
    np.testing.assert_allclose(h[..., 0] if h.ndim == 3 else h, m.height, atol=1 / 255)
    info = json.loads((tmp_path / "b" / "F_material.json").read_text())
    assert info["maps"]["height"] == "F_Height.png" and info["color_space"]["height"] == "linear"
    export_texture_set(tmp_path / "u", "F", m, preset="unreal", size=512)
    assert read_image(tmp_path / "u" / "T_F_H.png").shape[:2] == (512, 512)
    export_texture_set(tmp_path / "n", "F", set_material())
    assert not (tmp_path / "n" / "F_Height.png").exists()


def test_ambient_occlusion_from_the_height_map(tmp_path):
    """Pits darken, open ground stays 1, the map tiles like the height; it lands in Unreal's ORM red, the HDRP
    mask map's green and Blender's <name>_AO, and is 1 where there is no height map."""
    from app.export.occlusion import occlusion_from_height
    h, w = 64, 96
    yy, xx = np.mgrid[0:h, 0:w]
    height = np.full((h, w), 0.6, np.float32)
    height[(yy - 20) ** 2 + (xx - 30) ** 2 < 25] = 0.1                     # a pit
    ao = occlusion_from_height(height)
    assert ao[20, 30] < 0.9 and ao[50, 80] > 0.99 and ao.min() >= 0.5 and ao.max() <= 1.0
    np.testing.assert_allclose(occlusion_from_height(np.roll(height, (17, 40), (0, 1))),
                               np.roll(ao, (17, 40), (0, 1)), atol=1e-5)
    assert (occlusion_from_height(np.full((8, 8), 0.5)) == 1).all()

    m = Material("fabric", np.full((h, w, 3), 0.5, np.float32), height=height)
    export_texture_set(tmp_path / "u", "F", m, preset="unreal")
    orm = read_image(tmp_path / "u" / "T_F_ORM.png")
    np.testing.assert_allclose(orm[..., 0], ao, atol=1 / 255)
    export_texture_set(tmp_path / "h", "F", m, preset="unity_hdrp")
    mask = read_image(tmp_path / "h" / "F_MaskMap.png")
    np.testing.assert_allclose(mask[..., 1], ao, atol=1 / 255)
    assert (mask[..., 2] == 1).all()
    export_texture_set(tmp_path / "b", "F", m)
    stored = read_image(tmp_path / "b" / "F_AO.png")
    np.testing.assert_allclose(stored[..., 0] if stored.ndim == 3 else stored, ao, atol=1 / 255)
    export_texture_set(tmp_path / "n", "F", set_material(), preset="unreal")
    assert (read_image(tmp_path / "n" / "T_F_ORM.png")[..., 0] == 1).all()


@pytest.mark.parametrize("preset", ["blender", "unreal", "unity", "unity_hdrp", "gltf"])
@pytest.mark.parametrize("fmt", ["png", "exr"])
def test_every_exported_set_reads_back(tmp_path, preset, fmt):
    """The project reads its own sets whatever the preset and format: packed channels unpacked, EXR colour
    back to sRGB, DirectX normals marked as such, the height kept."""
    from renderer.texture_set import load_texture_set
    from app.export.sampling import decode_normal
    m = set_material()
    m.height = np.tile(np.linspace(0.2, 0.8, m.albedo.shape[1], dtype=np.float32), (m.albedo.shape[0], 1))
    export_texture_set(tmp_path / "s", "F", m, preset=preset, fmt=fmt)
    back = load_texture_set(tmp_path / "s")
    np.testing.assert_allclose(back.albedo, m.albedo, atol=2.5 / 255)
    np.testing.assert_allclose(back.roughness[..., 0] if back.roughness.ndim == 3 else back.roughness, 0.3, atol=1.5 / 255)
    np.testing.assert_allclose(back.metallic[..., 0] if back.metallic.ndim == 3 else back.metallic, 0.2, atol=1.5 / 255)
    n = decode_normal(back.normal.astype(np.float64))
    if back.normal_convention == "directx":
        n[..., 1] = -n[..., 1]
    expected = np.array([0.4, 0.2, 0.7]) / np.linalg.norm([0.4, 0.2, 0.7])
    np.testing.assert_allclose(n[0, 0], expected, atol=0.02)
    assert back.height is not None
    np.testing.assert_allclose(back.height, m.height, atol=1.5 / 255)


def test_data_maps_carry_no_colour_tags(tmp_path):
    """Base colour is tagged sRGB; normal, roughness, metallic, packed and height maps carry no sRGB, gAMA or
    cHRM chunk, so no importer decodes them as colour."""
    m = set_material()
    m.height = np.full(m.albedo.shape[:2], 0.5, np.float32)
    for preset in ("blender", "unreal", "unity", "unity_hdrp", "gltf"):
        export_texture_set(tmp_path / preset, "F", m, preset=preset)
        info = json.loads((tmp_path / preset / "F_material.json").read_text())
        for role, name in info["maps"].items():
            chunks = {c for c in (b"sRGB", b"gAMA", b"cHRM") if c in (tmp_path / preset / name).read_bytes()[:4096]}
            assert chunks == ({b"sRGB", b"gAMA", b"cHRM"} if role == "base_color" else set()), (preset, role)


def test_sheen_goes_into_the_glb_and_the_texture_set(tmp_path):
    """KHR_materials_sheen factors in both GLB modes (declared in extensionsUsed), the texture set's JSON and
    back through the project's reader; a material without sheen declares no extension."""
    from renderer.texture_set import load_texture_set
    m = checker_material(tilted_normal())
    m.sheen_color, m.sheen_roughness = (0.3, 0.25, 0.2), 0.6
    for mode in ("transform", "baked"):
        export_glb(tmp_path / f"{mode}.glb", quad_garment(), [PanelLook(m)] * 2, mode=mode)
        doc, _ = read_glb(tmp_path / f"{mode}.glb")
        assert "KHR_materials_sheen" in doc["extensionsUsed"]
        for material in doc["materials"]:
            sheen = material["extensions"]["KHR_materials_sheen"]
            assert sheen["sheenColorFactor"] == pytest.approx([0.3, 0.25, 0.2])
            assert sheen["sheenRoughnessFactor"] == pytest.approx(0.6)
    export_glb(tmp_path / "plain.glb", quad_garment(), [PanelLook(checker_material(tilted_normal()))] * 2,
               mode="baked")
    doc, _ = read_glb(tmp_path / "plain.glb")
    assert "KHR_materials_sheen" not in doc.get("extensionsUsed", [])
    export_texture_set(tmp_path / "set", "F", m, preset="unreal")
    info = json.loads((tmp_path / "set" / "F_material.json").read_text())
    assert info["sheen"]["color"] == pytest.approx([0.3, 0.25, 0.2]) and info["sheen"]["roughness"] == 0.6
    back = load_texture_set(tmp_path / "set")
    assert back.sheen_color == pytest.approx((0.3, 0.25, 0.2)) and back.sheen_roughness == pytest.approx(0.6)


def test_sheen_prior_follows_the_roughness_and_the_fabrics_hue():
    from inference.sheen_prior import SHEEN_MAX, sheen_prior
    red = np.zeros((8, 8, 3), np.float32)
    red[..., 0] = 0.6
    red[..., 1:] = 0.1
    none, _ = sheen_prior(red, np.full((8, 8), 0.4))
    assert none == (0.0, 0.0, 0.0)
    colour, rough = sheen_prior(red, np.full((8, 8), 0.95))
    assert max(colour) == pytest.approx(SHEEN_MAX) and colour[0] > colour[1] > 0 and 0 < rough <= 1
    mid, _ = sheen_prior(red, np.full((8, 8), 0.72))
    assert 0 < max(mid) < max(colour)
    with pytest.raises(ValueError, match="sheen_color"):
        Material("bad", red, sheen_color=(2.0, 0.0, 0.0))


def test_the_export_command_offers_every_preset():
    import argparse
    from app import export_command
    from app.export.texture_set import PRESETS
    sub = argparse.ArgumentParser().add_subparsers()
    export_command.add_parser(sub)
    parser = sub.choices["export"]
    preset = next(a for a in parser._actions if "--preset" in a.option_strings)
    assert tuple(preset.choices) == PRESETS
