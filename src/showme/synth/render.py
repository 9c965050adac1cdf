"""Offscreen rendering of the hand-object-arm scene with moderngl (EGL; Mesa's llvmpipe on a CPU).

The camera is static at the origin (OpenCV axes: x right, y down, z forward);
the scene (object frame) moves by ``cam_from_obj``. One frame gives RGB
(shaded, textured), depth (metres along the optical axis) and labels
(0 background, 1 hand, 2 object, 3 arm), plus the hand's unoccluded pixel
count to measure how much of it is visible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from showme.errors import ShowmeError
from showme.geometry.camera import Intrinsics

VERTEX_SHADER = """
#version 330
uniform mat4 mv;      // object -> camera (OpenCV axes)
uniform mat4 proj;    // camera (OpenCV) -> clip
in vec3 in_pos;
in vec3 in_normal;
in vec2 in_uv;
in vec3 in_color;
out vec3 v_normal;
out vec2 v_uv;
out vec3 v_color;
out float v_z;
void main() {
    vec4 p = mv * vec4(in_pos, 1.0);
    v_normal = mat3(mv) * in_normal;
    v_uv = in_uv;
    v_color = in_color;
    v_z = p.z;
    gl_Position = proj * p;
}
"""

FRAGMENT_SHADER = """
#version 330
uniform sampler2D tex;
uniform bool use_texture;
uniform float label;
uniform vec3 key_dir;     // direction the light travels, camera frame
uniform vec3 fill_dir;
uniform float key;
uniform float fill;
uniform float ambient;
in vec3 v_normal;
in vec2 v_uv;
in vec3 v_color;
in float v_z;
layout(location = 0) out vec4 out_color;
layout(location = 1) out vec4 out_label;
layout(location = 2) out float out_depth;
void main() {
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    vec3 albedo = use_texture ? texture(tex, vec2(v_uv.x, 1.0 - v_uv.y)).rgb : v_color;
    float lambert = ambient + key * max(dot(n, -key_dir), 0.0) + fill * max(dot(n, -fill_dir), 0.0);
    float spec = 0.12 * key * pow(max(dot(reflect(key_dir, n), vec3(0.0, 0.0, -1.0)), 0.0), 24.0);
    out_color = vec4(min(albedo * lambert + spec, vec3(1.0)), 1.0);
    out_label = vec4(label / 255.0, 0.0, 0.0, 1.0);
    out_depth = v_z;
}
"""


def projection_matrix(intr: Intrinsics, near: float = 0.02, far: float = 10.0) -> np.ndarray:
    """OpenCV camera coordinates to OpenGL clip space for ``intr`` (pixel centres at integers, image row 0
    at the top once the framebuffer is read and flipped)."""
    W, H = intr.width, intr.height
    P = np.zeros((4, 4))
    P[0, 0] = 2 * intr.fx / W
    P[0, 2] = 2 * (intr.cx + 0.5) / W - 1
    P[1, 1] = -2 * intr.fy / H
    P[1, 2] = 1 - 2 * (intr.cy + 0.5) / H
    P[2, 2] = (far + near) / (far - near)
    P[2, 3] = -2 * far * near / (far - near)
    P[3, 2] = 1.0
    return P


def _create_context():
    try:
        import moderngl
    except ImportError as e:
        raise ShowmeError(f"offscreen rendering is unavailable ({e})", None,
                          "run scripts/setup.sh (moderngl and Debian libegl1 libgl1-mesa-dri libegl-mesa0)") from None
    errors = []
    for backend in ("egl", None):
        try:
            return moderngl.create_standalone_context(backend=backend) if backend else \
                moderngl.create_standalone_context()
        except Exception as e:  # noqa: BLE001 - report every backend's failure
            errors.append(f"{backend or 'default'}: {e}")
    raise ShowmeError("cannot create an offscreen OpenGL context (" + "; ".join(errors) + ")", None,
                      "install Debian libegl1 libgl1-mesa-dri libegl-mesa0 (scripts/setup.sh does it)")


@dataclass
class Lighting:
    """A directional key light and a fill light (directions of travel in the camera frame), and ambient."""

    direction: np.ndarray
    intensity: float
    ambient: float
    fill_intensity: float


def random_lighting(rng: np.random.Generator) -> Lighting:
    d = np.array([rng.uniform(-0.6, 0.6), rng.uniform(0.2, 0.9), 1.0])  # from above-front, into the scene
    return Lighting(d / np.linalg.norm(d), float(rng.uniform(0.55, 0.85)), float(rng.uniform(0.25, 0.4)),
                    float(rng.uniform(0.1, 0.3)))


class _GpuMesh:
    def __init__(self, ctx, prog, mesh, label: int):
        import trimesh

        V = np.asarray(mesh.vertices, np.float32)
        N = np.asarray(mesh.vertex_normals, np.float32)
        F = np.asarray(mesh.faces, np.int32)
        uv = np.zeros((len(V), 2), np.float32)
        col = np.full((len(V), 3), 0.8, np.float32)
        self.texture = None
        vis = mesh.visual
        if isinstance(vis, trimesh.visual.texture.TextureVisuals) and vis.uv is not None and \
                getattr(vis.material, "image", None) is not None:
            uv = np.asarray(vis.uv, np.float32)
            img = np.asarray(vis.material.image.convert("RGB"))
            self.texture = ctx.texture((img.shape[1], img.shape[0]), 3, np.ascontiguousarray(img).tobytes())
            self.texture.build_mipmaps()
            import moderngl

            self.texture.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        else:
            vc = np.asarray(vis.vertex_colors)[:, :3] if hasattr(vis, "vertex_colors") else None
            if vc is not None and len(vc) == len(V):
                col = vc.astype(np.float32) / 255.0
        data = np.hstack([V, N, uv, col]).astype(np.float32)
        self.vbo = ctx.buffer(data.tobytes())
        self.ibo = ctx.buffer(F.tobytes())
        self.vao = ctx.vertex_array(prog, [(self.vbo, "3f 3f 2f 3f", "in_pos", "in_normal", "in_uv", "in_color")],
                                    self.ibo)
        self.label = label

    def release(self):
        for o in (self.vao, self.vbo, self.ibo, self.texture):
            if o is not None:
                o.release()


class SceneRenderer:
    """Renders one sequence's meshes (object, hand, arm; metres, object frame) through one camera, in a
    single pass with three outputs (colour, label, linear depth), on the CPU (Mesa llvmpipe) or a GPU."""

    def __init__(self, intr: Intrinsics, object_mesh, hand_mesh, arm_mesh, lighting: Lighting):
        import moderngl

        self.intr = intr
        self.ctx = _create_context()
        self.prog = self.ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=FRAGMENT_SHADER)
        size = (intr.width, intr.height)
        self.color = self.ctx.texture(size, 4, dtype="f1")
        self.label = self.ctx.texture(size, 1, dtype="f1")
        self.depth = self.ctx.texture(size, 1, dtype="f4")
        self.zbuf = self.ctx.depth_renderbuffer(size)
        self.fbo = self.ctx.framebuffer([self.color, self.label, self.depth], self.zbuf)
        self.meshes = {"object": _GpuMesh(self.ctx, self.prog, object_mesh, 2),
                       "hand": _GpuMesh(self.ctx, self.prog, hand_mesh, 1),
                       "arm": _GpuMesh(self.ctx, self.prog, arm_mesh, 3)}
        self.prog["proj"].write(projection_matrix(intr).T.astype("f4").tobytes())
        fill = np.array([-lighting.direction[0], -0.3, 1.0])
        self.prog["key_dir"].value = tuple(lighting.direction.astype(float))
        self.prog["fill_dir"].value = tuple((fill / np.linalg.norm(fill)).astype(float))
        self.prog["key"].value = lighting.intensity
        self.prog["fill"].value = lighting.fill_intensity
        self.prog["ambient"].value = lighting.ambient
        self.ctx.enable(moderngl.DEPTH_TEST)

    def _draw(self, names, cam_from_obj):
        self.fbo.use()
        self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.prog["mv"].write(np.asarray(cam_from_obj, np.float64).T.astype("f4").tobytes())
        for name in names:
            m = self.meshes[name]
            self.prog["use_texture"].value = m.texture is not None
            self.prog["label"].value = float(m.label)
            if m.texture is not None:
                m.texture.use(0)
                self.prog["tex"].value = 0
            m.vao.render()

    def _read(self, attachment: int, components: int, dtype: str):
        h, w = self.intr.height, self.intr.width
        raw = self.fbo.read(components=components, attachment=attachment, dtype=dtype)
        arr = np.frombuffer(raw, dtype=np.uint8 if dtype == "f1" else np.float32)
        return arr.reshape(h, w, components)[::-1]

    def render(self, cam_from_obj: np.ndarray, hand_alone: bool = True) -> dict:
        """``rgba`` HxWx4 uint8 (alpha = foreground), ``depth`` HxW float32 m (0 = nothing),
        ``labels`` HxW uint8 (0 bg, 1 hand, 2 object, 3 arm), ``hand_pixels_unoccluded`` (when asked)."""
        self._draw(("object", "hand", "arm"), cam_from_obj)
        out = {"rgba": np.ascontiguousarray(self._read(0, 4, "f1")),
               "labels": np.ascontiguousarray(self._read(1, 1, "f1")[..., 0]),
               "depth": np.ascontiguousarray(self._read(2, 1, "f4")[..., 0])}
        if hand_alone:
            self._draw(("hand",), cam_from_obj)
            out["hand_pixels_unoccluded"] = int(np.count_nonzero(self._read(1, 1, "f1")))
        return out

    def close(self) -> None:
        for m in self.meshes.values():
            m.release()
        for o in (self.fbo, self.color, self.label, self.depth, self.zbuf, self.prog):
            o.release()
        self.ctx.release()


def background_depth(intr: Intrinsics, distance_m: float, tilt: np.ndarray) -> np.ndarray:
    """``HxW`` depth (m) of a wall plane ``n . X = distance`` with normal ``n = normalize([tx, ty, 1])``."""
    n = np.array([tilt[0], tilt[1], 1.0])
    n /= np.linalg.norm(n)
    u, v = np.meshgrid(np.arange(intr.width), np.arange(intr.height))
    x = (u - intr.cx) / intr.fx
    y = (v - intr.cy) / intr.fy
    return (distance_m / (n[0] * x + n[1] * y + n[2])).astype(np.float32)


def motion_blur(rgba: np.ndarray, shift_px: np.ndarray) -> np.ndarray:
    """Blur ``rgba`` (foreground with alpha) along the 2-D image motion ``shift_px`` (pixels per exposure);
    only the foreground's bounding box (grown by the blur length) is filtered."""
    import cv2

    length = float(np.linalg.norm(shift_px))
    if length < 1.5:
        return rgba
    k = int(np.ceil(length)) | 1
    kernel = np.zeros((k, k), np.float32)
    c = k // 2
    d = shift_px / length
    for t in np.linspace(-length / 2, length / 2, 4 * k):
        x, y = int(round(c + t * d[0])), int(round(c + t * d[1]))
        if 0 <= x < k and 0 <= y < k:
            kernel[y, x] = 1.0
    kernel /= kernel.sum()
    ys, xs = np.nonzero(rgba[..., 3])
    if len(ys) == 0:
        return rgba
    h, w = rgba.shape[:2]
    y0, y1 = max(ys.min() - k, 0), min(ys.max() + k + 1, h)
    x0, x1 = max(xs.min() - k, 0), min(xs.max() + k + 1, w)
    box = rgba[y0:y1, x0:x1]
    a = box[..., 3:4].astype(np.float32) / 255.0
    pb = cv2.filter2D(box[..., :3].astype(np.float32) * a, -1, kernel, borderType=cv2.BORDER_CONSTANT)
    ab = cv2.filter2D(a[..., 0], -1, kernel, borderType=cv2.BORDER_CONSTANT)[..., None]
    rgb = np.where(ab > 1e-4, pb / np.maximum(ab, 1e-4), 0)
    out = rgba.copy()
    out[y0:y1, x0:x1] = np.concatenate([np.clip(rgb, 0, 255), np.clip(ab * 255, 0, 255)], axis=2).astype(np.uint8)
    return out


def composite(rgba: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Foreground over background (``HxWx3`` uint8)."""
    a = rgba[..., 3:4].astype(np.float32) / 255.0
    return np.clip(rgba[..., :3] * a + background * (1 - a), 0, 255).astype(np.uint8)


class NoiseBank:
    """Pre-drawn noise fields (seeded), reused with random offsets: per-frame sensor noise at a
    fraction of the cost of drawing it anew."""

    def __init__(self, rng: np.random.Generator, height: int, width: int, count: int = 4):
        self.rng = rng
        self.h, self.w = height, width
        self.gauss = rng.standard_normal((count, 2 * height, 2 * width), dtype=np.float32)
        self.uniform = rng.random((count, 2 * height, 2 * width), dtype=np.float32)

    def _field(self, bank: np.ndarray) -> np.ndarray:
        i = int(self.rng.integers(len(bank)))
        y, x = int(self.rng.integers(self.h)), int(self.rng.integers(self.w))
        return bank[i, y:y + self.h, x:x + self.w]

    def gaussian(self) -> np.ndarray:
        return self._field(self.gauss)

    def uniform01(self) -> np.ndarray:
        return self._field(self.uniform)


def sensor_noise(rgb: np.ndarray, bank: NoiseBank, sigma: float) -> np.ndarray:
    """Additive Gaussian noise of ``sigma`` grey levels (the same field on the three channels, plus a
    shifted one for colour noise)."""
    if sigma <= 0:
        return rgb
    n = (bank.gaussian() * sigma)[..., None]
    return np.clip(rgb.astype(np.float32) + n, 0, 255).astype(np.uint8)


def realsense_depth_noise(depth: np.ndarray, bank: NoiseBank, hole_rate: float = 0.01) -> np.ndarray:
    """RealSense-like degradation: noise growing with z^2, 0.25 mm quantisation, holes at depth edges
    (half of the pixels next to a jump over 2 cm) and sparse random dropouts."""
    d = depth.astype(np.float32)
    valid = d > 0
    noisy = d + bank.gaussian() * (0.0005 + 0.0015 * d * d)
    noisy = np.round(noisy / 0.00025) * 0.00025
    gy, gx = np.gradient(d)
    u = bank.uniform01()
    edge = (np.hypot(gx, gy) > 0.02) & (u < 0.5)
    drop = bank.uniform01() < hole_rate
    noisy[edge | drop | ~valid] = 0.0
    return noisy.astype(np.float32)
