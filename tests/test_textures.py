"""Picture textures: TOML parts, UV-mapped GLB meshes, mip-mapped sampling, the chessboard's frame."""

import cv2
import numpy as np
import pytest
from conftest import about

from oovpipe.errors import UserError
from oovpipe.geometry import Camera, Pose, project
from oovpipe.objects import load_object
from oovpipe.synth.render import RenderConfig, render

FLAT = RenderConfig(ambient=(1.0, 1.0), diffuse=(0.0, 0.0), tint=0.0, noise_std=(0.0, 0.0), blur_prob=0.0)
QUAD = (0.2, 0.15)   # metres; seen head-on from 1 m at f = 1000 px it covers 200 x 150 px


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(float) - b.astype(float)) ** 2)
    return 10 * np.log10(255**2 / max(mse, 1e-9))


def picture(w: int = 200, h: int = 150) -> np.ndarray:
    """A picture with smooth gradients, edges and text, nothing symmetric: [h x w x 3] uint8 RGB."""
    y, x = np.mgrid[0:h, 0:w]
    img = np.stack([x * 255 // w, y * 255 // h, 128 + 0 * x], axis=2).astype(np.uint8)
    cv2.rectangle(img, (20, 20), (80, 60), (255, 255, 255), -1)
    cv2.circle(img, (150, 100), 30, (20, 20, 200), -1)
    cv2.putText(img, "oov", (30, 130), cv2.FONT_HERSHEY_SIMPLEX, 1.2, (0, 0, 0), 3)
    return img


def head_on(distance: float = 1.0, f: float = 1000.0, size: tuple[int, int] = (240, 190)) -> tuple[Camera, Pose]:
    """A camera on the +z axis looking down at the origin, image x along +x and image y along -y."""
    w, h = size
    cam = Camera(np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]]), w, h)
    return cam, Pose(np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, distance]))


def crop(img: np.ndarray, cam: Camera, w_px: int, h_px: int) -> np.ndarray:
    cx, cy = (cam.width - w_px) // 2, (cam.height - h_px) // 2
    return img[cy:cy + h_px, cx:cx + w_px]


def test_textured_quad_head_on_reproduces_the_picture(tmp_path):
    cv2.imwrite(str(tmp_path / "pic.png"), cv2.cvtColor(picture(), cv2.COLOR_RGB2BGR))
    (tmp_path / "quad.toml").write_text(
        'name = "quad"\n[keypoints]\nnames = ["c"]\npoints = [[0, 0, 0]]\n'
        f'[[parts]]\ncenter = [0, 0, -0.0005]\nsize = [{QUAD[0]}, {QUAD[1]}, 0.001]\ncolor = [255, 255, 255]\n'
        'texture = "pic.png"\ntexture_faces = ["+z"]\n')
    cam, pose = head_on()
    img = render(load_object(tmp_path / "quad.toml"), cam, pose, np.random.default_rng(0), FLAT,
                 np.zeros((cam.height, cam.width, 3), np.uint8)).image
    got = crop(img, cam, 200, 150)
    assert psnr(got, picture()) > 30
    assert psnr(got[:, ::-1], picture()) < 20      # not mirrored
    assert psnr(got[::-1], picture()) < 20         # not upside down


def test_glb_with_a_texture_renders_it(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    from PIL import Image

    w, h = QUAD
    v = np.array([[-w / 2, -h / 2, 0], [w / 2, -h / 2, 0], [w / 2, h / 2, 0], [-w / 2, h / 2, 0]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    mesh = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False,
                           visual=trimesh.visual.TextureVisuals(uv=uv, image=Image.fromarray(picture())))
    mesh.export(tmp_path / "quad.glb")
    (tmp_path / "quad.toml").write_text('name = "quad"\nmesh = "quad.glb"\n[keypoints]\nnames = ["c"]\n'
                                        'points = [[0, 0, 0]]\n')
    obj = load_object(tmp_path / "quad.toml")
    assert len(obj.mesh.pictures) == 1
    cam, pose = head_on()
    img = render(obj, cam, pose, np.random.default_rng(0), FLAT, np.zeros((cam.height, cam.width, 3), np.uint8)).image
    assert psnr(crop(img, cam, 200, 150), picture()) > 25


def test_a_distant_pattern_is_averaged_not_aliased():
    """The chessboard 6 m away (its 25 mm squares ~4 px): the mip-mapped render matches a 6x
    supersampled one; picking single texels (the mip level forced to 0) does not."""
    board = load_object("chessboard")
    rng = np.random.default_rng(0)
    cam, pose = head_on(distance=6.0, size=(96, 72))
    R = cv2.Rodrigues(np.array([0.3, 0.2, 0.5]))[0]
    pose = Pose(R @ pose.R, pose.t)
    bg = np.zeros((cam.height, cam.width, 3), np.uint8)
    got = render(board, cam, pose, rng, FLAT, bg).image
    big_cam = Camera(np.diag([6.0, 6.0, 1.0]) @ cam.K + np.array([[0, 0, 2.5], [0, 0, 2.5], [0, 0, 0]]), 576, 432)
    big = render(board, big_cam, pose, rng, FLAT, np.zeros((432, 576, 3), np.uint8)).image
    ref = cv2.resize(big, (96, 72), interpolation=cv2.INTER_AREA)
    import oovpipe.raster as r

    real = r.uv_footprint
    r.uv_footprint = lambda face, uv: np.zeros(face.shape, np.float32)
    try:
        aliased = render(board, cam, pose, rng, FLAT, bg).image
    finally:
        r.uv_footprint = real
    assert psnr(got, ref) > 25
    assert psnr(got, ref) > psnr(aliased, ref) + 3


def test_chessboard_frame_is_opencvs():
    """findChessboardCorners on renders turned every way returns (-100, +62.5) mm first when the
    square diagonally outside it is black, and the corners row by row along +x."""
    board = load_object("chessboard")
    grid = np.array([[-0.1 + 0.025 * c, 0.0625 - 0.025 * r, 0] for r in range(6) for c in range(9)])
    cam = Camera(np.array([[600.0, 0, 319.5], [0, 600, 239.5], [0, 0, 1]]), 640, 480)
    for k, turn in enumerate(np.radians([0, 60, 135, 200, 290])):
        Rz = cv2.Rodrigues(np.array([0, 0, turn]))[0]
        tilt = cv2.Rodrigues(np.array([0.3, -0.2, 0]))[0]
        pose = Pose(tilt @ Rz @ np.diag([1.0, -1.0, -1.0]), np.array([0.01, -0.02, 0.7]))
        img = render(board, cam, pose, np.random.default_rng(k), FLAT, np.full((480, 640, 3), 60, np.uint8)).image
        gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        ok, c = cv2.findChessboardCorners(gray, (9, 6))
        assert ok
        c = c.reshape(-1, 2)
        outside = np.round(c[0] - (c[1] - c[0]) / 2 - (c[9] - c[0]) / 2).astype(int)
        black = gray[outside[1], outside[0]] < 128
        expect = project(cam, pose, grid)
        assert np.abs((c if black else c[::-1]) - expect).max() < 1.0


@pytest.mark.parametrize("part,match", [
    ('texture = "missing.png"', "not found"),
    ('texture = "notimage.png"', "not a readable image"),
    ('texture = "chessboard:axb"', "COLSxROWS"),
    ('texture = "wood"\ntexture_faces = ["+w"]', "texture_faces"),
    ('texture = "wood"\ntexture_extent = [0.1]', "texture_extent"),
])
def test_bad_texture_names_the_part(tmp_path, part, match):
    (tmp_path / "notimage.png").write_text("not a picture")
    (tmp_path / "x.toml").write_text('name = "x"\n[keypoints]\nnames = ["a"]\npoints = [[0, 0, 0]]\n'
                                     f'[[parts]]\ncenter = [0, 0, 0]\nsize = [1, 1, 1]\n{part}\n')
    with pytest.raises(UserError, match=about(tmp_path / "x.toml", match)):
        load_object(tmp_path / "x.toml")
