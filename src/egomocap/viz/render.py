"""Headless mesh rendering with moderngl on EGL (Mesa's llvmpipe on a CPU-only machine).

One :class:`Renderer` holds a GL context and a framebuffer of one size. ``draw`` takes meshes in
a camera's OpenCV frame (x right, y down, z forward) and the camera's ``K`` in this package's
pixel convention (origin at the image's top-left corner), and returns an RGBA image whose row 0
is the top of the image, so it lies exactly over the frame it was rendered for.

Projection (OpenCV K to GL clip space, derived from u = fx X/Z + cx, v = fy Y/Z + cy with
NDC x = 2u/W - 1 and NDC y = 1 - 2v/H)::

    x_c = (2 fx / W) X + (2 cx / W - 1) Z
    y_c = -(2 fy / H) Y + (1 - 2 cy / H) Z
    z_c = (f + n) / (f - n) Z - 2 f n / (f - n),   w_c = Z
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.contact import vertex_normals

VERTEX_SHADER = """
#version 330
uniform mat4 proj;
in vec3 in_pos;
in vec3 in_normal;
in vec4 in_color;
out vec3 v_normal;
out vec3 v_pos;
out vec4 v_color;
void main() {
    gl_Position = proj * vec4(in_pos, 1.0);
    v_normal = in_normal;
    v_pos = in_pos;
    v_color = in_color;
}
"""

FRAGMENT_SHADER = """
#version 330
uniform int lit;
uniform vec3 key;                              // towards the key light, camera frame
in vec3 v_normal;
in vec3 v_pos;
in vec4 v_color;
out vec4 f_color;
void main() {
    if (lit == 0) { f_color = v_color; return; }
    vec3 n = normalize(v_normal);
    vec3 view = normalize(-v_pos);
    if (dot(n, view) < 0.0) n = -n;            // two-sided lighting
    float diffuse = max(dot(n, normalize(key)), 0.0);
    float rim = pow(1.0 - max(dot(n, view), 0.0), 2.0);
    float shade = 0.35 + 0.55 * diffuse + 0.25 * rim;
    f_color = vec4(v_color.rgb * shade, v_color.a);
}
"""


KEY_LIGHT = (-0.4, -0.8, -0.5)  # camera frame: from above-left of the camera (y is down)


@dataclass
class Mesh:
    vertices: np.ndarray  # [N, 3] in the camera frame
    faces: np.ndarray     # [F, 3]
    color: tuple[float, float, float, float] = (0.75, 0.8, 0.95, 1.0)


def projection(K: np.ndarray, width: int, height: int, near: float, far: float) -> np.ndarray:
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    P = np.zeros((4, 4))
    P[0, 0], P[0, 2] = 2 * fx / width, 2 * cx / width - 1
    P[1, 1], P[1, 2] = -2 * fy / height, 1 - 2 * cy / height
    P[2, 2], P[2, 3] = (far + near) / (far - near), -2 * far * near / (far - near)
    P[3, 2] = 1.0
    return P


class Renderer:
    def __init__(self, width: int, height: int):
        import moderngl

        self.width, self.height = int(width), int(height)
        self.ctx = moderngl.create_standalone_context(backend="egl")
        self.prog = self.ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=FRAGMENT_SHADER)
        self.fbo = self.ctx.framebuffer(color_attachments=[self.ctx.renderbuffer((self.width, self.height), 4)],
                                        depth_attachment=self.ctx.depth_renderbuffer((self.width, self.height)))

    def release(self) -> None:
        self.fbo.release()
        self.prog.release()
        self.ctx.release()

    def draw(self, meshes: list[Mesh], K: np.ndarray, lines: list[tuple[np.ndarray, tuple]] = (),
             near: float = 0.05, far: float = 500.0, background=(0, 0, 0, 0), depth: bool = False,
             light=KEY_LIGHT):
        """RGBA uint8 [H, W, 4]; alpha 0 where nothing was drawn.

        ``light``: the direction towards the key light in the camera frame (a sun, for renders
        whose shadows it casts: ``synth/shadows.py``).
        ``lines``: (segments [M, 2, 3] in the camera frame, RGBA colour) drawn unlit.
        ``depth``: also return the camera-frame z [H, W] of what was drawn (inf elsewhere).
        """
        import moderngl

        ctx = self.ctx
        self.fbo.use()
        ctx.viewport = (0, 0, self.width, self.height)
        ctx.clear(*[c / 255 if isinstance(c, int) and c > 1 else c for c in background], depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST | moderngl.BLEND)
        ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        self.prog["proj"].write(projection(K, self.width, self.height, near, far).T.astype("f4").tobytes())
        self.prog["key"].value = tuple(float(x) for x in light)
        for m in meshes:
            v = np.asarray(m.vertices, np.float32)
            f = np.asarray(m.faces, np.int32)
            n = vertex_normals(v.astype(np.float64), f).astype(np.float32)
            col = np.tile(np.asarray(m.color, np.float32), (len(v), 1))
            self._draw(np.hstack([v, n, col]), f.reshape(-1), moderngl.TRIANGLES, lit=1)
        for seg, colour in lines:
            seg = np.asarray(seg, np.float32).reshape(-1, 3)
            col = np.tile(np.asarray(colour, np.float32), (len(seg), 1))
            self._draw(np.hstack([seg, np.zeros_like(seg), col]), None, moderngl.LINES, lit=0)
        data = self.fbo.read(components=4, alignment=1)
        img = np.frombuffer(data, np.uint8).reshape(self.height, self.width, 4)[::-1].copy()  # GL row 0: bottom
        if not depth:
            return img
        d = np.frombuffer(self.fbo.read(components=1, attachment=-1, dtype="f4", alignment=1), np.float32)
        d = d.reshape(self.height, self.width)[::-1].astype(np.float64)
        z_ndc = 2 * d - 1
        z = 2 * far * near / (far + near - z_ndc * (far - near))
        z[d >= 1.0] = np.inf
        return img, z

    def _draw(self, interleaved: np.ndarray, index: np.ndarray | None, mode, lit: int) -> None:
        vbo = self.ctx.buffer(interleaved.astype("f4").tobytes())
        ibo = self.ctx.buffer(index.astype("i4").tobytes()) if index is not None else None
        vao = self.ctx.vertex_array(self.prog, [(vbo, "3f 3f 4f", "in_pos", "in_normal", "in_color")],
                                    index_buffer=ibo)
        self.prog["lit"].value = lit
        vao.render(mode)
        vao.release()
        vbo.release()
        if ibo is not None:
            ibo.release()


def composite(frame_bgr: np.ndarray, rgba: np.ndarray, opacity: float = 0.7) -> np.ndarray:
    """The render laid over a BGR frame, its alpha scaled by ``opacity``."""
    a = rgba[..., 3:4].astype(np.float32) / 255 * opacity
    rgb = rgba[..., 2::-1].astype(np.float32)  # RGBA to BGR
    return (frame_bgr.astype(np.float32) * (1 - a) + rgb * a).astype(np.uint8)
